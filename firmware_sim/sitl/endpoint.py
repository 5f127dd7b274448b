"""One MAVLink endpoint of the vehicle: a datagram port (a UDP socket or an in-memory link),
its link seam, its own MAVLink encoder (sequence numbers and signing link id), its stream
rates and the senders it sends telemetry to.

Receiving. Each datagram is parsed on its own, from a fresh state (``protocols.framing``), so
a truncated frame from one sender never eats the next sender's frame. With signing on, every
frame is checked by the vehicle's one ``StreamTable`` (shared by all three endpoints, so a
frame captured on one link is a replay on the others) before anything acts on it. A sender is
learned as a peer (``peers.PeerTable``) only from a datagram that held an accepted frame. A
radio endpoint judges the sender as its datagram arrives, before the air (the radio's ground
side knows who is plugged into it), and decodes what the air hands up afterwards.

Sending. The timestamp of every signed frame comes from the vehicle's ``SigningClock``, which
follows its clock (``Sitl``), not a counter of frames.
"""

from __future__ import annotations

from collections import Counter

from firmware_sim.sitl.link_seam import LinkSeam, PassThrough
from firmware_sim.sitl.peers import PeerTable
from firmware_sim.sitl.streams import StreamSchedule
from firmware_sim.sitl.udp import DatagramPort
from protocols.base import encode, mavlink
from protocols.framing import Decoded, decode_datagram, new_parser
from protocols.signing import SigningClock, StreamTable, Verdict, sign_with

LINK_IDS = {"wired": 0, "2g4": 1, "40m": 2}
MAX_SENDERS = 1024  # MAVLink senders whose address is remembered, per endpoint (> one poll)
M = mavlink


class MavEndpoint:
    """Decode what arrives, encode what leaves, through the seam (module docstring).
    ``signing``: the vehicle's stream table (its key and clock), None when signing is off;
    ``assumed_period_s``: a ground station's heartbeat period until measured (peers)."""

    def __init__(self, name: str, port: DatagramPort, system: int, component: int = 1,
                 seam: LinkSeam | None = None, signing: StreamTable | None = None,
                 now: float = 0.0, assumed_period_s: float = 1.0) -> None:
        self.name = name
        self.port = port
        self.seam: LinkSeam = seam or PassThrough()
        self._direct = isinstance(self.seam, PassThrough)
        self.streams = StreamSchedule(name, now)
        self.peers = PeerTable(assumed_period_s=assumed_period_s)
        self._enc = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
        self._parser = new_parser()
        self.signing = signing
        self._clock: SigningClock | None = None
        if signing is not None:
            sign_with(self._enc, signing.key, LINK_IDS.get(name, 3))
            self._clock = signing.clock
        # Where each MAVLink sender (system, component) was last heard from: a reply
        # addressed to it goes there alone, so a flood of requests from strangers is answered
        # to the strangers, not to every ground station on the link.
        self._senders: dict[tuple[int, int], tuple[str, int]] = {}
        self.rejected_frames = 0
        self.refused: Counter[Verdict] = Counter()  # by signing verdict, since the start

    def poll(self, now: float, limit: int = 256) -> list[mavlink.MAVLink_message]:
        """Decoded messages that arrived and were accepted (the rest are counted)."""
        out: list[mavlink.MAVLink_message] = []
        for datagram, addr in self.port.receive(limit):
            if self._direct:
                decoded = self._decode(datagram)
                self._learn(addr, decoded, now)
                out.extend(decoded.messages)
                continue
            # Who sent it is known here, before the air; nothing is kept from this look.
            self._learn(addr, decode_datagram(datagram, self._parser, self.signing,
                                              commit=False), now)
            for delivered in self.seam.uplink(datagram, now):
                out.extend(self._decode(delivered).messages)
        return out

    def _decode(self, datagram: bytes) -> Decoded:
        decoded = decode_datagram(datagram, self._parser, self.signing)
        self.rejected_frames += decoded.rejected
        self.refused.update(decoded.refused)
        return decoded

    def _learn(self, addr: tuple[str, int], decoded: Decoded, now: float) -> None:
        msgs = decoded.messages
        if self.signing is not None:  # what passes unsigned (RADIO_STATUS) proves nothing
            msgs = [m for m in msgs if m.get_msgId() not in self.signing.allow_unsigned]
        if not msgs:
            return  # nothing valid (or nothing signed): the sender is not a peer
        gcs = any(m.get_msgId() == M.MAVLINK_MSG_ID_HEARTBEAT and m.type == M.MAV_TYPE_GCS
                  for m in msgs)
        self.peers.heard(addr, now, gcs)
        senders = self._senders
        for m in msgs:
            key = (m.get_srcSystem(), m.get_srcComponent())
            senders.pop(key, None)
            senders[key] = addr
        while len(senders) > MAX_SENDERS:
            senders.pop(next(iter(senders)))  # the longest unheard

    def send(self, msgs: list[mavlink.MAVLink_message], now: float) -> None:
        peers = self.peers.addresses
        for msg in msgs:
            if self._clock is not None:
                self._enc.signing.timestamp = self._clock.next()
            frame = encode(msg, self._enc)
            to = self._reply_address(msg) if self._direct else None
            for out in self.seam.downlink(frame, now):
                if to is None:
                    self.port.send(out, peers)
                else:
                    self.port.send(out, (to,), default=False)

    def _reply_address(self, msg: mavlink.MAVLink_message) -> tuple[str, int] | None:
        """Where a message addressed to one sender goes: where that sender was last heard
        from; None (every peer) for a broadcast or a sender not heard here. A radio's far end
        is one ground side, so only direct links route."""
        to = getattr(msg, "reply_to", None)  # set on a reply that carries no target field
        if to is None:
            to = (getattr(msg, "target_system", 0), getattr(msg, "target_component", 0))
        if not to[0]:
            return None
        return self._senders.get(to)

    def tick(self, now: float) -> list[mavlink.MAVLink_message]:
        """Deliver what the seam held back; returns uplink messages now due."""
        down, up = self.seam.tick(now)
        if down:
            peers = self.peers.addresses
            for frame in down:
                self.port.send(frame, peers)
        out: list[mavlink.MAVLink_message] = []
        for frame in up:
            out.extend(self._decode(frame).messages)
        return out

    def close(self) -> None:
        self.port.close()
