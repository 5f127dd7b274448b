"""One MAVLink endpoint of the vehicle: a datagram port (a UDP socket or an in-memory link),
its link seam, its own MAVLink encoder (sequence numbers and signing per link) and decoder, and
its own stream rates."""

from __future__ import annotations

from firmware_sim.sitl.link_seam import LinkSeam, PassThrough
from firmware_sim.sitl.streams import StreamSchedule
from firmware_sim.sitl.udp import DatagramPort
from protocols.base import encode, mavlink

LINK_IDS = {"wired": 0, "2g4": 1, "40m": 2}


class MavEndpoint:
    """Decode what arrives, encode what leaves, through the seam."""

    def __init__(self, name: str, port: DatagramPort, system: int, component: int = 1,
                 seam: LinkSeam | None = None, signing_key: bytes | None = None,
                 now: float = 0.0, sign_epoch_us: int = 0) -> None:
        self.name = name
        self.port = port
        self.seam: LinkSeam = seam or PassThrough()
        self.streams = StreamSchedule(name, now)
        self._enc = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
        self._dec = mavlink.MAVLink(None)
        self._dec.robust_parsing = True
        if signing_key is not None:
            # Signing timestamps count 10 µs units since 2015-01-01 (mavlink.io signing).
            stamp = max(0, sign_epoch_us - 1420070400 * 1_000_000) // 10
            for m in (self._enc, self._dec):
                m.signing.secret_key = signing_key
                m.signing.link_id = LINK_IDS.get(name, 3)
                m.signing.timestamp = stamp
                m.signing.allow_unsigned_callback = None
            self._enc.signing.sign_outgoing = True
        self.rejected_frames = 0

    def poll(self, now: float, limit: int = 256) -> list[mavlink.MAVLink_message]:
        """Decoded messages that arrived (bad frames are counted and dropped)."""
        out: list[mavlink.MAVLink_message] = []
        for datagram, _addr in self.port.receive(limit):
            for delivered in self.seam.uplink(datagram, now):
                out.extend(self._decode(delivered))
        return out

    def _decode(self, data: bytes) -> list[mavlink.MAVLink_message]:
        try:
            msgs = self._dec.parse_buffer(data) or []
        except Exception:  # a hostile datagram must never stop the vehicle
            self.rejected_frames += 1
            return []
        good = []
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                self.rejected_frames += 1
            else:
                good.append(msg)
        return good

    def send(self, msgs: list[mavlink.MAVLink_message], now: float) -> None:
        for msg in msgs:
            frame = encode(msg, self._enc)
            for out in self.seam.downlink(frame, now):
                self.port.send(out)

    def tick(self, now: float) -> list[mavlink.MAVLink_message]:
        """Deliver what the seam held back; returns uplink messages now due."""
        down, up = self.seam.tick(now)
        for frame in down:
            self.port.send(frame)
        out: list[mavlink.MAVLink_message] = []
        for frame in up:
            out.extend(self._decode(frame))
        return out

    def close(self) -> None:
        self.port.close()
