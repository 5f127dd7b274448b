"""The packet channel of one band: the ``LinkSeam`` a SITL radio endpoint passes its traffic
through (sans-IO: bytes and simulated time in, bytes out).

Per direction (``down`` vehicle → ground, ``up`` ground → vehicle), for each datagram:

1. the transmit queue: a datagram that does not fit in the radio's ``queue_bytes`` buffer is
   dropped; otherwise it is serialised at the band's bit rate after whatever is ahead of it
   (both directions share the air on a half-duplex band);
2. loss: a blackout fault loses it; otherwise the Gilbert-Elliott chain steps (a bad state
   loses it), and bit errors lose it with the budget's packet error rate for its real length
   (``1 − (1 − BER)^bits``, noncoherent BFSK at the current geometry, minus any injected
   extra loss) — the receiver's CRC discards it and counts an rx error;
3. delay: air time, then ``latency_s`` plus an exponential jitter of mean ``jitter_s``,
   delivered in order unless a reorder fault holds it back;
4. corrupt / duplicate faults flip bits (delivered: the MAVLink CRC rejects it downstream) or
   send a second copy.

Randomness comes from the ``numpy.random.Generator`` given, drawn in blocks, so the same seed
and the same calls give the same losses. Geometry comes from ``update_geometry`` (the SITL
calls it each step) or a ``geometry_fn(now)``; the budget is recomputed lazily when it
changed, at most every ``refresh_interval_s``.

Several ground antennas (``ground`` a sequence: a plan's ``[[antennas]]`` of the band) act as
a selection-diversity ground station: at each budget refresh the channel uses the antenna
whose worse direction has the larger margin for the reference frame (the first on a tie),
for both directions, as ``missions.predict`` takes the best of a band's antennas.
"""

from __future__ import annotations

import heapq
import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from link_models import rf
from link_models.bands import Band, GilbertElliott
from link_models.bands import band as get_band
from link_models.budget import (
    DIRECTIONS,
    Budget,
    Direction,
    GroundAntenna,
    LinkGeometry,
    antenna_position_ned,
    link_budget,
    path_loss,
)
from link_models.faults import NO_EFFECTS, Effects, Fault, FaultError, FaultSet, fold
from link_models.media import medium as get_medium
from link_models.radio_status import RadioStatus, sik_units
from world.fluids import Fluid

_RANDOM_BLOCK = 4096
# Below this SNR the receiver does not even detect a preamble: a lost frame is silence, not an
# rx error.
DETECT_SNR_DB = 0.0
# A direction whose frames would take longer than this to arrive is reported down: the
# shortest time a MAVLink peer waits before calling the link lost (MAVSDK 3 s; QGroundControl
# 3.5 s, MAVProxy 5 s).
LINK_LOST_DELAY_S = 3.0
# Home on the slipway, the antenna a little above the ground: the geometry until told otherwise.
DEFAULT_GEOMETRY = LinkGeometry((0.0, 0.0, -0.13), submerged=False)


@dataclass
class DirectionStats:
    """Counters of one direction since the channel was made."""

    offered: int = 0  # datagrams handed to the transmitter
    delivered: int = 0  # datagrams handed to the receiver's host (copies included)
    lost_channel: int = 0  # bit errors at the budget's PER
    lost_burst: int = 0  # Gilbert-Elliott bad state
    lost_fault: int = 0  # blackout, or a degrade fault's extra loss probability
    dropped_queue: int = 0  # transmit buffer full
    corrupted: int = 0  # delivered with flipped bits (corrupt fault)
    duplicated: int = 0
    reordered: int = 0
    rx_errors: int = 0  # frames heard but failing the radio CRC
    bytes_offered: int = 0
    bytes_delivered: int = 0
    airtime_s: float = 0.0

    @property
    def lost(self) -> int:
        return self.lost_channel + self.lost_burst + self.lost_fault

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["lost"] = self.lost
        return d


class _Air:
    """When the air (or one direction's transmitter) is next free."""

    __slots__ = ("free_at",)

    def __init__(self) -> None:
        self.free_at = -math.inf


class _Direction:
    __slots__ = ("air", "bad", "budget", "heap", "last_delivery", "log_good_bit", "name",
                 "queue", "queued", "stats")

    def __init__(self, name: Direction, air: _Air) -> None:
        self.name: Direction = name
        self.stats = DirectionStats()
        self.air = air
        self.queue: deque[tuple[float, int]] = deque()  # (transmission end, bytes)
        self.queued = 0
        self.heap: list[tuple[float, int, bytes]] = []
        self.last_delivery = -math.inf
        self.bad = False
        self.budget: Budget | None = None
        self.log_good_bit = 0.0  # log(1 − BER) with the current faults' extra loss


def _floats(values: Any) -> list[float]:
    """Plain floats from an array or a sequence (numpy's scalars are slow to compute with)."""
    return values.tolist() if isinstance(values, np.ndarray) else [float(v) for v in values]


class BandChannel:
    """One band's channel between the vehicle's radio and the ground's (a ``LinkSeam``).

    ``band``: ``"2g4"``, ``"40m"`` or a ``Band``. ``rng``: a seeded generator (or an int
    seed). ``water``: the fluid the vehicle is in (preset name, ``Fluid`` or ``rf.Dielectric``);
    ``surface``: what lies under the air path for the two-ray term (default the same water).
    ``ground``: the ground antenna, or several (the best at each refresh serves: see the
    module docstring; ``ground`` is then the one in use, ``grounds`` all of them). Geometry:
    ``geometry`` to start with, then either ``update_geometry(...)`` or a
    ``geometry_fn(now) -> LinkGeometry`` polled on each packet.
    """

    def __init__(self, band: Band | str, rng: np.random.Generator | int | None = None, *,
                 water: str | Fluid | rf.Dielectric = "fresh",
                 ground: GroundAntenna | Sequence[GroundAntenna] | None = None,
                 geometry: LinkGeometry | None = None,
                 geometry_fn: Callable[[float], LinkGeometry] | None = None,
                 surface: str | Fluid | rf.Dielectric | None = None,
                 refresh_interval_s: float = 0.02,
                 radio_status_interval_s: float | None = None) -> None:
        self.band = get_band(band)
        if rng is None or isinstance(rng, (int, np.integer)):
            rng = np.random.default_rng(rng)
        if not isinstance(rng, np.random.Generator):
            raise TypeError("rng must be a numpy.random.Generator or an int seed")
        if not (math.isfinite(refresh_interval_s) and refresh_interval_s >= 0.0):
            raise ValueError("refresh_interval_s must be >= 0")
        if radio_status_interval_s is not None and not (
                math.isfinite(radio_status_interval_s) and radio_status_interval_s > 0.0):
            raise ValueError("radio_status_interval_s must be > 0 (or None for off)")
        self.radio_status_interval_s = radio_status_interval_s
        self._next_status = 0.0
        self._sik: Any = None
        self.rng = rng
        self.medium = get_medium(water)
        self.surface = None if surface is None else get_medium(surface)
        if ground is None:
            grounds: tuple[GroundAntenna, ...] = (GroundAntenna(),)
        elif isinstance(ground, GroundAntenna):
            grounds = (ground,)
        else:
            grounds = tuple(ground)
            if not grounds:
                raise ValueError("a channel needs at least one ground antenna")
            if not all(isinstance(g, GroundAntenna) for g in grounds):
                raise TypeError("ground must be a GroundAntenna or a sequence of them")
        self.grounds = grounds
        self.ground_index = 0  # which of ``grounds`` serves now
        self.ground = grounds[0]
        self.geometry_fn = geometry_fn
        self.refresh_interval_s = refresh_interval_s
        self.now = 0.0
        self.faults = FaultSet()
        self._geometry = geometry or DEFAULT_GEOMETRY
        # A pose given by update_pose, turned into a LinkGeometry only when a packet or a
        # query needs it: the SITL gives one every 10 ms, most of which no packet follows.
        self._pose: tuple[Any, Any, bool | None] | None = None
        self._budget_geometry: LinkGeometry | None = None
        self._budget_time = -math.inf
        shared = _Air()
        # by name, as callers give a direction ("down", "up"; _dir says if it is neither)
        self._dirs: dict[str, _Direction] = {
            d: _Direction(d, shared if self.band.half_duplex else _Air()) for d in DIRECTIONS}
        self._seq = 0
        self._u: list[float] = []
        self._ui = 0
        self._fx: dict[str, Effects] = {d: NO_EFFECTS for d in DIRECTIONS}
        self._fx_window = (math.inf, -math.inf)  # empty: fold on first use
        self._fx_version = -1
        self._refresh(force=True)

    # -- geometry and budget -----------------------------------------------------------------
    @property
    def geometry(self) -> LinkGeometry:
        return self._current_geometry()

    def _current_geometry(self) -> LinkGeometry:
        pose = self._pose
        if pose is not None:
            self._pose = None
            self._geometry = LinkGeometry(antenna_position_ned(
                pose[0], pose[1], self.band.antenna_offset_body_m), pose[2])
        return self._geometry

    def update_geometry(self, geometry: LinkGeometry, now: float | None = None) -> None:
        """Where the vehicle's antenna is now (from the physics truth). Cheap: the budget is
        recomputed when next needed."""
        if not isinstance(geometry, LinkGeometry):
            raise TypeError("geometry must be a LinkGeometry")
        self._geometry = geometry
        self._pose = None
        if now is not None:
            self._advance(now)

    def update_pose(self, position_ned_m: Any, attitude_wxyz: Any, submerged: bool | None = None,
                    now: float | None = None) -> None:
        """``update_geometry`` from the vehicle's CoM position and attitude quaternion, with
        the band's antenna offset (computed when next needed)."""
        self._pose = (_floats(position_ned_m), _floats(attitude_wxyz), submerged)
        if now is not None:
            self._advance(now)

    def _refresh(self, force: bool = False) -> None:
        g = self._current_geometry()
        if not force and g == self._budget_geometry:
            return
        if (not force and self._budget_geometry is not None
                and self.now - self._budget_time < self.refresh_interval_s
                and g.in_water == self._budget_geometry.in_water):
            return
        best: tuple[float, int, dict[Direction, Budget]] | None = None
        for i, ground in enumerate(self.grounds):
            p = path_loss(self.band, g, self.medium, ground, self.surface)
            budgets = {d: link_budget(self.band, g, self.medium, d, ground, path=p)
                       for d in DIRECTIONS}
            worst = min(b.margin_db for b in budgets.values())
            if best is None or worst > best[0]:
                best = (worst, i, budgets)
        assert best is not None
        _, self.ground_index, budgets = best
        self.ground = self.grounds[self.ground_index]
        for d in self._dirs.values():
            d.budget = budgets[d.name]
        self._budget_geometry = g
        self._budget_time = self.now
        self._fx_version = -1  # the per-bit error rates depend on the budget

    def budget(self, direction: str = "down", frame_bytes: int | None = None,
               extra_loss_db: float | None = None) -> Budget:
        """The budget now, of ``direction``, for a frame (default the reference one) and the
        active faults' extra loss (unless given)."""
        self._refresh()
        d = self._dir(direction)
        assert d.budget is not None
        if extra_loss_db is None:
            extra_loss_db = self._effects(direction).extra_loss_db
        if frame_bytes is None and extra_loss_db == 0.0:
            return d.budget
        return link_budget(self.band, self._current_geometry(), self.medium, d.name, self.ground,
                           frame_bytes=frame_bytes, extra_loss_db=extra_loss_db,
                           path=d.budget.path)

    # -- faults ------------------------------------------------------------------------------
    def add_fault(self, fault: Fault, now: float | None = None) -> int:
        """Add a fault (validated, also against this band: ``Fault.check_band``); it starts at
        ``now`` (default the channel's time) unless it has a ``start_s``. Returns its id."""
        return self.add_faults([fault], now)[0]

    def add_faults(self, faults: list[Fault], now: float | None = None) -> list[int]:
        """Add several faults, all or none: if one is refused (``FaultError``: the reason),
        none is added. The channel's bounds (``link_models.faults``: how far ahead, how many)
        are checked for the whole batch first."""
        t = self.now if now is None else now
        self.faults.check(faults, t)
        for f in faults:
            f.check_band(self.band)
        ids = [self.faults.add(f, t) for f in faults]
        self._fx_version = -1
        return ids

    def remove_fault(self, fault_id: int) -> bool:
        return self.faults.remove(fault_id)

    def clear_faults(self, kind: str | None = None, direction: str | None = None) -> int:
        """Remove faults (all, or of a kind / direction); returns how many."""
        return self.faults.clear(kind, direction)

    def active_faults(self, now: float | None = None) -> list[Fault]:
        return self.faults.active(self.now if now is None else now)

    def _effects(self, direction: str, t: float | None = None) -> Effects:
        t = self.now if t is None else t
        lo, hi = self._fx_window
        if self._fx_version != self.faults.version or not (lo <= t < hi):
            active = self.faults.active(t)
            self._fx = {d: fold(active, d) for d in DIRECTIONS}
            self._fx_window = self.faults.window(t)
            self._fx_version = self.faults.version
            for d in self._dirs.values():
                self._set_ber(d, self._fx[d.name].extra_loss_db)
        return self._fx[direction]

    def _set_ber(self, d: _Direction, extra_loss_db: float) -> None:
        assert d.budget is not None
        ebn0 = 10.0 ** ((d.budget.ebn0_db - extra_loss_db) / 10.0)
        ber = rf.ber_noncoherent_bfsk(ebn0)
        d.log_good_bit = math.log1p(-ber) if ber < 1.0 else -math.inf

    # -- the seam ----------------------------------------------------------------------------
    def downlink(self, datagram: bytes, now: float) -> list[bytes]:
        """Vehicle → ground. Returns what is delivered at once (normally nothing: see tick)."""
        return self._send(self._dirs["down"], datagram, now)

    def uplink(self, datagram: bytes, now: float) -> list[bytes]:
        """Ground → vehicle."""
        return self._send(self._dirs["up"], datagram, now)

    def tick(self, now: float) -> tuple[list[bytes], list[bytes]]:
        """Datagrams due by ``now``: (to the ground, to the vehicle).

        With ``radio_status_interval_s`` set, each radio also injects its RADIO_STATUS into
        its own host's stream at that interval, as SiK radios do: the ground radio's goes to
        the ground, the vehicle radio's to the vehicle. It never crosses the air, so it
        arrives even when the link is dead (which is why QGroundControl ignores it for
        liveness).
        """
        self._advance(now)
        to_ground = self._due(self._dirs["down"], now)
        to_vehicle = self._due(self._dirs["up"], now)
        if self.radio_status_interval_s is not None and now >= self._next_status:
            to_ground.append(self._status_frame("ground", now))
            to_vehicle.append(self._status_frame("vehicle", now))
            self._next_status = max(self._next_status + self.radio_status_interval_s, now)
        return to_ground, to_vehicle

    def _status_frame(self, side: str, now: float) -> bytes:
        if self._sik is None:
            from link_models.radio_status import SIK_COMPONENT_ID, SIK_SYSTEM_ID
            from protocols.base import encode, mavlink
            self._sik = {s: mavlink.MAVLink(None, srcSystem=SIK_SYSTEM_ID,
                                            srcComponent=SIK_COMPONENT_ID)
                         for s in ("ground", "vehicle")}
        from protocols.base import encode
        return encode(self.radio_status(side, now).to_message(), self._sik[side])

    def next_delivery_s(self, direction: str | None = None) -> float:
        """When the next held datagram falls due (inf if none): of one direction or both.
        Lets a caller sleep until then instead of polling ``tick``."""
        dirs = DIRECTIONS if direction is None else (self._dir(direction).name,)
        return min((self._dirs[d].heap[0][0] for d in dirs if self._dirs[d].heap),
                   default=math.inf)

    def _advance(self, now: float) -> None:
        if now > self.now:
            self.now = now
        elif now < self.now - 1e-9:
            raise ValueError(f"time went backwards: {now!r} after {self.now!r}")

    def _due(self, d: _Direction, now: float) -> list[bytes]:
        heap = d.heap
        if not heap or heap[0][0] > now:
            return []
        out = []
        st = d.stats
        while heap and heap[0][0] <= now:
            data = heapq.heappop(heap)[2]
            out.append(data)
            st.delivered += 1
            st.bytes_delivered += len(data)
        return out

    def _uniform(self) -> float:
        if self._ui >= len(self._u):
            self._u = self.rng.random(_RANDOM_BLOCK).tolist()
            self._ui = 0
        u = self._u[self._ui]
        self._ui += 1
        return u

    def _send(self, d: _Direction, datagram: bytes, now: float) -> list[bytes]:
        if now > self.now:
            self.now = now
        elif now < self.now - 1e-9:
            raise ValueError(f"time went backwards: {now!r} after {self.now!r}")
        if self.geometry_fn is not None:
            self._geometry = self.geometry_fn(now)
        if self._pose is not None or self._geometry is not self._budget_geometry:
            self._refresh()
        b = self.band
        st = d.stats
        n = len(datagram)
        st.offered += 1
        st.bytes_offered += n
        fx = self._effects(d.name, now)

        # 1. The transmit buffer, then the air.
        q = d.queue
        while q and q[0][0] <= now:
            d.queued -= q.popleft()[1]
        if d.queued + n > b.queue_bytes:
            st.dropped_queue += 1
            return []
        packets = -(-n // b.max_payload_bytes) if n else 1
        bits = 8 * n + packets * b.frame_overhead_bits
        rate = b.bit_rate_bps if fx.bit_rate_bps is None else fx.bit_rate_bps
        airtime = bits / rate + packets * b.packet_gap_s
        air = d.air
        start = now if air.free_at < now else air.free_at
        end = start + airtime
        air.free_at = end
        q.append((end, n))
        d.queued += n
        st.airtime_s += airtime
        if start > now:
            fx = self._effects(d.name, start)  # faults as they are when it goes out

        # 2. Loss.
        if fx.blackout:
            st.lost_fault += 1
            return []
        u = self._uniform
        ge: GilbertElliott = fx.bursts or b.bursts
        if d.bad:
            if u() < ge.r:
                d.bad = False
        elif ge.p > 0.0 and u() < ge.p:
            d.bad = True
        loss_ge = ge.loss_bad if d.bad else ge.loss_good
        budget = d.budget
        assert budget is not None
        if loss_ge > 0.0 and (loss_ge >= 1.0 or u() < loss_ge):
            st.lost_burst += 1
            if budget.snr_db - fx.extra_loss_db >= DETECT_SNR_DB:
                st.rx_errors += 1
            return []
        per = -math.expm1(bits * d.log_good_bit) if d.log_good_bit != -math.inf else 1.0
        if per > 0.0 and u() < per:
            st.lost_channel += 1
            if budget.snr_db - fx.extra_loss_db >= DETECT_SNR_DB:
                st.rx_errors += 1
            return []
        if fx.loss_probability > 0.0 and u() < fx.loss_probability:
            st.lost_fault += 1
            return []

        # 3. Delay, order.
        t = end + b.latency_s + fx.extra_latency_s
        if b.jitter_s > 0.0:
            t -= b.jitter_s * math.log(1.0 - u())
        if fx.reorder_probability > 0.0 and u() < fx.reorder_probability:
            t += fx.reorder_delay_s  # held back: later packets overtake it
            st.reordered += 1
        else:
            if t < d.last_delivery:
                t = d.last_delivery
            d.last_delivery = t

        # 4. Corruption and duplicates.
        data = datagram
        if fx.corrupt_probability > 0.0 and n and u() < fx.corrupt_probability:
            data = self._flip(datagram, fx.bit_flips)
            st.corrupted += 1
        self._seq += 1
        heapq.heappush(d.heap, (t, self._seq, data))
        if fx.duplicate_probability > 0.0 and u() < fx.duplicate_probability:
            self._seq += 1
            t2 = t + max(fx.duplicate_delay_s, airtime)
            heapq.heappush(d.heap, (t2, self._seq, data))
            d.last_delivery = max(d.last_delivery, t2)
            st.duplicated += 1
        if t <= now:
            return self._due(d, now)
        return []

    def _flip(self, datagram: bytes, flips: int) -> bytes:
        buf = bytearray(datagram)
        nbits = 8 * len(buf)
        # Distinct positions, so the flips cannot cancel out and the frame really changes.
        for pos in self.rng.choice(nbits, size=min(flips, nbits), replace=False).tolist():
            buf[pos >> 3] ^= 1 << (pos & 7)
        return bytes(buf)

    # -- what others read --------------------------------------------------------------------
    def _dir(self, direction: str) -> _Direction:
        try:
            return self._dirs[direction]
        except KeyError:
            raise ValueError(f"direction must be 'down' or 'up', got {direction!r}") from None

    def stats(self, direction: str) -> DirectionStats:
        """A copy of the counters of ``direction``."""
        s = self._dir(direction).stats
        return DirectionStats(**{f.name: getattr(s, f.name) for f in fields(s)})

    def queue_bytes(self, direction: str, now: float | None = None) -> int:
        """Bytes in ``direction``'s transmit buffer (not yet fully on the air)."""
        d = self._dir(direction)
        t = self.now if now is None else now
        q = d.queue
        while q and q[0][0] <= t:
            d.queued -= q.popleft()[1]
        return d.queued

    def queue_free_fraction(self, direction: str, now: float | None = None) -> float:
        """Free share of ``direction``'s transmit buffer, 0..1 (RADIO_STATUS.txbuf / 100)."""
        return 1.0 - self.queue_bytes(direction, now) / self.band.queue_bytes

    def delivery_probability(self, direction: str, now: float | None = None) -> float:
        """Long-run chance a reference frame gets through now: budget PER, the burst chain's
        loss, and the faults (0 in a blackout)."""
        t = self.now if now is None else now
        fx = self._effects(direction, t)
        if fx.blackout:
            return 0.0
        b = self.budget(direction)
        ge = fx.bursts or self.band.bursts
        return (1.0 - b.per) * (1.0 - ge.loss_rate) * (1.0 - fx.loss_probability)

    def frame_delay_s(self, direction: str, now: float | None = None) -> float:
        """How long a reference frame offered now would take to arrive, if not lost: the wait
        for the air, its air time at the rate in force, the latencies, and the frames still in
        flight ahead of it (delivery is in order). What a peer sees as lag."""
        d = self._dir(direction)
        t = self.now if now is None else now
        fx = self._effects(d.name, t)
        b = self.band
        start = t if d.air.free_at < t else d.air.free_at
        arrive = (start + b.airtime_s(b.reference_frame_bytes, fx.bit_rate_bps)
                  + b.latency_s + fx.extra_latency_s)
        return max(arrive, d.last_delivery) - t

    def is_up(self, direction: str, now: float | None = None) -> bool:
        """A direction is up while at least half the reference frames get through, and a
        frame sent now would arrive within ``LINK_LOST_DELAY_S``: a link whose frames are
        all late is down to every peer, whatever its loss."""
        return (self.delivery_probability(direction, now) >= 0.5
                and self.frame_delay_s(direction, now) <= LINK_LOST_DELAY_S)

    def link_state(self, now: float | None = None) -> dict[str, Any]:
        """The link-state publication (``amphib/<sysid>/link/<band>/state``), JSON-ready."""
        t = self.now if now is None else now
        self._refresh()
        g = self._current_geometry()
        out: dict[str, Any] = {"band": self.band.name, "time_s": t,
                               "geometry": {"antenna_ned_m": list(g.antenna_ned_m),
                                            "in_water": g.in_water, "depth_m": g.depth_m},
                               "ground": self.ground_state()}
        for name in DIRECTIONS:
            b = self.budget(name)
            fx = self._effects(name, t)
            p_ok = self.delivery_probability(name, t)
            delay = self.frame_delay_s(name, t)
            out[name] = {
                "up": p_ok >= 0.5 and delay <= LINK_LOST_DELAY_S,
                "delay_s": round(delay, 6),
                "rssi_dbm": round(b.rssi_dbm, 2) if not fx.blackout else round(b.noise_dbm, 2),
                "rx_power_dbm": round(b.rx_power_dbm, 2),
                "noise_dbm": round(b.noise_dbm, 2),
                "snr_db": round(b.snr_db, 2),
                "margin_db": round(b.margin_db, 2),
                "per": b.per,
                "delivery_probability": p_ok,
                "queue_bytes": self.queue_bytes(name, t),
                "counters": self._dirs[name].stats.as_dict(),
                "faults": [f.to_dict() for f in self.faults.active(t) if f.applies_to(name)],
            }
        return out

    def ground_state(self) -> dict[str, Any]:
        """The ground antenna in use (JSON-ready): its index among ``grounds`` and how many
        there are, its position and height, and its horizontal distance to the vehicle's
        antenna in the budget now in force."""
        self._refresh()
        g = self.ground
        budget = self._dirs["down"].budget
        assert budget is not None
        return {"index": self.ground_index, "of": len(self.grounds), "north_m": g.north_m,
                "east_m": g.east_m, "height_m": g.height_m,
                "horizontal_m": round(budget.path.horizontal_m, 3)}

    def radio_status(self, side: str, now: float | None = None) -> RadioStatus:
        """RADIO_STATUS fields as the ``side`` ("vehicle" or "ground") SiK radio reports them:
        local rssi/noise of what it receives, the remote radio's as rem*, its receive errors,
        0 corrected (no FEC modelled) and its transmit buffer's free percentage."""
        t = self.now if now is None else now
        if side == "ground":
            rx, tx = "down", "up"
        elif side == "vehicle":
            rx, tx = "up", "down"
        else:
            raise ValueError(f"side must be 'vehicle' or 'ground', got {side!r}")
        b_rx, b_tx = self.budget(rx), self.budget(tx)
        rssi = b_rx.noise_dbm if self._effects(rx, t).blackout else b_rx.rssi_dbm
        remrssi = b_tx.noise_dbm if self._effects(tx, t).blackout else b_tx.rssi_dbm
        return RadioStatus(
            rssi=sik_units(rssi), remrssi=sik_units(remrssi),
            noise=sik_units(b_rx.noise_dbm), remnoise=sik_units(b_tx.noise_dbm),
            rxerrors=self._dirs[rx].stats.rx_errors & 0xFFFF, fixed=0,
            txbuf=max(0, min(100, round(100.0 * self.queue_free_fraction(tx, t)))))


def make_channels(rng: np.random.Generator | int | None = None, *,
                  grounds: Mapping[str, GroundAntenna | Sequence[GroundAntenna]] | None = None,
                  **kwargs: Any) -> dict[str, BandChannel]:
    """One channel per band, each with its own generator spawned from ``rng`` (so adding
    traffic on one band does not change the other's draws). ``grounds``: each band's ground
    antenna(s) (a band missing keeps ``ground``, by default the one at home); the other
    keywords go to every ``BandChannel``."""
    if rng is None or isinstance(rng, (int, np.integer)):
        rng = np.random.default_rng(rng)
    from link_models.bands import BANDS
    grounds = dict(grounds or {})
    unknown = sorted(set(grounds) - set(BANDS))
    if unknown:
        raise ValueError(f"no such band {', '.join(map(repr, unknown))} "
                         f"(bands: {', '.join(BANDS)})")
    children = rng.spawn(len(BANDS))
    out = {}
    for name, child in zip(BANDS, children, strict=True):
        band_kwargs = dict(kwargs)
        if name in grounds:
            band_kwargs["ground"] = grounds[name]
        out[name] = BandChannel(name, child, **band_kwargs)
    return out


__all__ = ["DEFAULT_GEOMETRY", "BandChannel", "DirectionStats", "Fault", "FaultError",
           "make_channels"]
