"""Where an endpoint sends its telemetry besides its ground address: the senders it has heard,
in a bounded table (sans-IO; times are the caller's seconds).

A sender is learned only from a datagram that held a MAVLink frame the endpoint accepted
(signed, when signing is on); a stray byte teaches nothing. The table holds ``max_peers``
learned senders. A ground station is a sender whose HEARTBEAT says MAV_TYPE_GCS: it stays
*established* while it keeps beating: it may miss ``HOLD_BEATS`` of its own heartbeat periods
(the last interval between two of its beats, so that a sped-up SITL does not drop a client that
beats in wall time). When the table is full a newcomer takes the place of the least recently heard
sender that is not an established ground station; if every place holds one, the newcomer is
not learned. So a flood of new senders can never evict a ground station that is still there.
"""

from __future__ import annotations

from dataclasses import dataclass

Address = tuple[str, int]
MAX_PEERS = 8
HOLD_BEATS = 10


@dataclass
class _Peer:
    last_heard: float
    last_beat: float | None = None
    period_s: float | None = None  # between its last two GCS heartbeats


class PeerTable:
    """The learned senders of one endpoint (module docstring). ``assumed_period_s``: a ground
    station's heartbeat period until two have come (simulated seconds per beat)."""

    def __init__(self, max_peers: int = MAX_PEERS, assumed_period_s: float = 1.0) -> None:
        self.max_peers = max_peers
        self.assumed_period_s = assumed_period_s
        self._peers: dict[Address, _Peer] = {}
        self.refused = 0  # newcomers not learned: every place held a ground station

    @property
    def addresses(self) -> list[Address]:
        return list(self._peers)

    def established(self, addr: Address, now: float) -> bool:
        """``addr`` is a ground station that is still beating."""
        peer = self._peers.get(addr)
        if peer is None or peer.last_beat is None:
            return False
        period = peer.period_s if peer.period_s is not None else self.assumed_period_s
        return now - peer.last_beat <= HOLD_BEATS * max(period, 1.0)

    def heard(self, addr: Address, now: float, gcs_heartbeat: bool = False) -> bool:
        """A datagram from ``addr`` held an accepted frame (a GCS HEARTBEAT among them if
        ``gcs_heartbeat``). False if it was not learned (the table is full of ground
        stations)."""
        peer = self._peers.get(addr)
        if peer is None:
            if len(self._peers) >= self.max_peers and not self._make_room(now):
                self.refused += 1
                return False
            peer = self._peers[addr] = _Peer(now)
        peer.last_heard = now
        if gcs_heartbeat:
            if peer.last_beat is not None and now > peer.last_beat:
                peer.period_s = now - peer.last_beat
            peer.last_beat = now
        return True

    def _make_room(self, now: float) -> bool:
        evictable = [a for a in self._peers if not self.established(a, now)]
        if not evictable:
            return False
        del self._peers[min(evictable, key=lambda a: self._peers[a].last_heard)]
        return True
