"""The health of one link, from what arrives on it (sans-IO: messages and the time in, state out).

- Life: any message from a vehicle counts, not only HEARTBEAT; RADIO_STATUS never does, since
  a ground radio reports its own status even when the air side is gone. A link is down once a
  vehicle has been silent on it for ``timeout_s`` (1.4 s, so that loss is declared within
  1.5 s; QGroundControl takes 3.5 s, MAVSDK 3 s, MAVProxy 5 s).
- Loss: from the gaps in each sender's 8-bit sequence numbers, over the last ``WINDOW_S``.
- Round trip: from TIMESYNC. We send ``TIMESYNC(tc1=0, ts1=our ns)``; the vehicle answers with
  ``tc1`` = its clock and ``ts1`` = ours echoed.
- RSSI: from RADIO_STATUS (SiK scale 0-254, as the radio reports it).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from protocols.base import mavlink

LINK_TIMEOUT_S = 1.4
WINDOW_S = 10.0
TIMESYNC_INTERVAL_S = 1.0
_MAX_PENDING_SYNCS = 16


@dataclass(frozen=True)
class LinkState:
    """One link as the operator sees it. Ages and round trip in seconds, loss in percent."""

    name: str
    up: bool
    heard: bool  # anything from a vehicle ever arrived
    age_s: float | None  # since the last message from a vehicle
    loss_pct: float | None  # over the last WINDOW_S
    rtt_s: float | None
    rssi: int | None
    remrssi: int | None
    received: int
    lost: int

    def as_dict(self) -> dict[str, object]:
        def r(v: float | None, n: int) -> float | None:
            return None if v is None else round(v, n)
        return {"up": self.up, "heard": self.heard, "age_s": r(self.age_s, 3),
                "loss_pct": r(self.loss_pct, 1), "rtt_ms": r(None if self.rtt_s is None
                                                              else self.rtt_s * 1e3, 1),
                "rssi": self.rssi, "remrssi": self.remrssi, "received": self.received,
                "lost": self.lost}

    def short(self) -> str:
        if not self.heard:
            return f"{self.name} never heard"
        if not self.up:
            return f"{self.name} DOWN ({self.age_s:.1f} s)"
        loss = "" if self.loss_pct is None else f" loss {self.loss_pct:.0f}%"
        rtt = "" if self.rtt_s is None else f" rtt {self.rtt_s * 1e3:.0f} ms"
        return f"{self.name} up{loss}{rtt}"


class LinkMonitor:
    """Watches one named link; ``own_system`` is ours (our own echoes never count as life)."""

    def __init__(self, name: str, own_system: int = 255, timeout_s: float = LINK_TIMEOUT_S
                 ) -> None:
        self.name = name
        self.own_system = own_system
        self.timeout_s = timeout_s
        self.last_heard: dict[int, float] = {}  # vehicle sysid -> time (s)
        self.received = 0
        self.lost = 0
        self.rssi: int | None = None
        self.remrssi: int | None = None
        self.rtt_s: float | None = None
        self._seq: dict[tuple[int, int], int] = {}
        self._window: deque[tuple[float, int, int]] = deque()  # (time, received, lost)
        self._window_got = 0  # the window's sums, kept as it moves
        self._window_lost = 0
        self._syncs: deque[int] = deque()  # ts1 values we sent, ns
        self._next_sync = 0.0

    # -- input --

    def observe(self, msg: mavlink.MAVLink_message, now: float) -> list[mavlink.MAVLink_message]:
        """Account for one decoded message; returns a TIMESYNC answer if the vehicle asked."""
        kind = msg.get_type()
        if kind == "RADIO_STATUS":
            self.rssi, self.remrssi = int(msg.rssi), int(msg.remrssi)
            return []
        system = msg.get_srcSystem()
        if system == self.own_system:
            return []
        self.last_heard[system] = now
        self._count_sequence(msg, now)
        if kind == "TIMESYNC":
            return self._timesync(msg, now)
        return []

    def _count_sequence(self, msg: mavlink.MAVLink_message, now: float) -> None:
        key = (msg.get_srcSystem(), msg.get_srcComponent())
        seq = msg.get_seq()
        gap = 0
        last = self._seq.get(key)
        if last is not None:
            gap = (seq - last - 1) % 256
            if gap > 128:  # a duplicate or a reordered frame, not 200 lost ones
                gap = 0
        self._seq[key] = seq
        self.received += 1
        self.lost += gap
        self._window.append((now, 1, gap))
        self._window_got += 1
        self._window_lost += gap
        self._trim(now)

    def _trim(self, now: float) -> None:
        window = self._window
        while window and window[0][0] < now - WINDOW_S:
            _, got, gap = window.popleft()
            self._window_got -= got
            self._window_lost -= gap

    def _timesync(self, msg: mavlink.MAVLink_message, now: float) -> list[mavlink.MAVLink_message]:
        if msg.tc1 == 0:  # the vehicle asks us: answer with our clock
            return [mavlink.MAVLink_timesync_message(int(now * 1e9), msg.ts1)]
        if msg.ts1 in self._syncs:
            self._syncs.remove(msg.ts1)
            rtt = now - msg.ts1 / 1e9
            if 0.0 <= rtt < 30.0:
                self.rtt_s = rtt if self.rtt_s is None else 0.7 * self.rtt_s + 0.3 * rtt
        return []

    # -- output --

    def due_timesync(self, now: float) -> mavlink.MAVLink_message | None:
        """A TIMESYNC request to send now, once every TIMESYNC_INTERVAL_S."""
        if now < self._next_sync:
            return None
        self._next_sync = now + TIMESYNC_INTERVAL_S
        ts1 = int(now * 1e9)
        self._syncs.append(ts1)
        while len(self._syncs) > _MAX_PENDING_SYNCS:
            self._syncs.popleft()
        return mavlink.MAVLink_timesync_message(0, ts1)

    def is_up(self, now: float, system: int | None = None) -> bool:
        """True while ``system`` (or any vehicle) was heard within the timeout."""
        if system is None:
            return any(now - t <= self.timeout_s for t in self.last_heard.values())
        t = self.last_heard.get(system)
        return t is not None and now - t <= self.timeout_s

    def age_s(self, now: float, system: int | None = None) -> float | None:
        times = list(self.last_heard.values()) if system is None else (
            [self.last_heard[system]] if system in self.last_heard else [])
        return None if not times else now - max(times)

    def loss_pct(self, now: float) -> float | None:
        self._trim(now)
        got, lost = self._window_got, self._window_lost
        if got + lost == 0:
            return None
        return 100.0 * lost / (got + lost)

    def state(self, now: float, system: int | None = None) -> LinkState:
        age = self.age_s(now, system)
        return LinkState(self.name, self.is_up(now, system), age is not None, age,
                         self.loss_pct(now), self.rtt_s, self.rssi, self.remrssi,
                         self.received, self.lost)


def best_link(monitors: dict[str, LinkMonitor], now: float, system: int,
              preference: tuple[str, ...] = ("wired", "2g4", "40m")) -> str | None:
    """The link to send on: the first live one in ``preference`` order (then any other live
    one); if none is live, the one heard most recently; None if none was ever heard."""
    live = [n for n in monitors if monitors[n].is_up(now, system)]
    if live:
        return min(live, key=lambda n: preference.index(n) if n in preference
                   else len(preference))
    heard = [(m.last_heard.get(system, -math.inf), n) for n, m in monitors.items()]
    t, name = max(heard, default=(-math.inf, None))
    return name if t > -math.inf else None
