"""Faults as data: what to break on a link, which way, from when and for how long.

A ``Fault`` is one of six frozen, validated dataclasses, one per kind (``Blackout``,
``Degrade``, ``Corrupt``, ``Duplicate``, ``Reorder``, ``Bandwidth``: a tagged union, its
tag ``kind`` the name on the wire); ``make_fault(kind, ...)`` and ``fault_from_dict`` build
one from a name and values, as the command line and the zenoh plane give them. ``FaultSet``
holds a channel's faults and folds the active ones into the ``Effects`` the packet channel
applies. Times are simulated seconds. Bad input raises ``FaultError`` with the reason,
before anything is changed.

Kinds and their magnitudes (defaults in brackets):

| kind | magnitudes |
| --- | --- |
| blackout | none: every packet lost |
| degrade | extra_loss_db [0] dB off the budget, loss_probability [0] extra independent |
|         | loss, extra_latency_s [0], burst_p/burst_r: a Gilbert-Elliott chain replacing |
|         | the band's |
| corrupt | probability [1], bit_flips [1] per corrupted packet (delivered, for the CRC to reject) |
| duplicate | probability [1], delay_s [0.005] between the copies |
| reorder | probability [0.5] a packet is held back, delay_s [0.1] how long |
| bandwidth | bit_rate_bps (required): the air rate while it lasts |

``blackout(channel, seconds=5)`` and friends are context managers over a channel (or a
mapping band → channel with ``band=``), driven by simulated time.

Every number is bounded by what the link models can mean, because a fault arrives from
outside (the zenoh plane) and an absurd one used to kill a link for good. The bounds (``MAX_*``
below, with why) hold per fault and, where faults add up, for the sum; a channel holds at most
``MAX_FAULTS_PER_CHANNEL`` faults, active and pending together. After a fault ends or is
cleared the link works again: frames already in flight keep their delay, and each effect that
can outlast a fault (a slowed buffer draining, frames held by latency) lasts at most
``MAX_AFTERMATH_S`` more; both together, twice that.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from contextlib import AbstractContextManager, contextmanager
from dataclasses import MISSING, dataclass, fields, replace
from typing import Any, ClassVar, Protocol

from link_models.bands import Band, GilbertElliott

FAULT_DIRECTIONS = ("up", "down", "both")
MAX_BIT_FLIPS = 64

# -- the bounds (docs/link_models.md, "Faults") ---------------------------------------------
MAX_AFTERMATH_S = 10.0
"""How long one effect of a fault may outlast it (draining, or latency): MAVLink peers call a
link lost after 3-5 s of silence (MAVSDK 3 s, QGroundControl 3.5 s, MAVProxy 5 s), so a frame
more than 10 s late is, to every peer, a frame lost; a blackout says that honestly."""
MAX_EXTRA_LATENCY_S = MAX_AFTERMATH_S
"""degrade ``extra_latency_s``, alone and summed over the active faults; also the ``delay_s``
of duplicate and reorder faults. Delivery is in order, so a frame held this long holds up
the ones behind it: the bound is the aftermath."""
MAX_DRAIN_S = MAX_AFTERMATH_S
"""A bandwidth fault's rate must let the band's full transmit buffer onto the air within this
(``min_bit_rate_bps``): frames queued at the low rate are sent at it, after the fault too."""
MAX_BIT_RATE_BPS = 1e9
"""A bandwidth fault may also raise the rate (a test that wants no queueing): up to 1 Gb/s,
a thousand times the fastest band."""
MAX_EXTRA_LOSS_DB = 200.0
"""Three times the best SNR any geometry gives (64 dB: 40 MHz at 1 m); more changes nothing."""
MAX_DURATION_S = 86_400.0
"""A day of simulated time; longer is "until cleared" (no duration)."""
MAX_LEAD_S = 3_600.0
"""How far ahead a fault may start (``start_s`` or a schedule's ``after_s``): an hour of
simulated time, beyond either battery; pending faults are state the SITL keeps."""
MAX_FAULTS_PER_CHANNEL = 64
"""Active and pending together on one band: more than any scenario here needs (a minute of
one-second faults), few enough that refolding them stays in microseconds."""


class FaultError(ValueError):
    """A fault that cannot be applied; the message says why."""


def min_bit_rate_bps(band: Band) -> float:
    """The least bandwidth-fault rate on ``band``: its full transmit buffer (``queue_bytes``)
    gets onto the air within ``MAX_DRAIN_S`` (2g4: about 2.1 kb/s, 40m: about 0.86 kb/s)."""
    gaps = band.air_packets(band.queue_bytes) * band.packet_gap_s
    return band.air_bits(band.queue_bytes) / (MAX_DRAIN_S - gaps)


def _number(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise FaultError(f"{name} must be a finite number, got {v!r}")
    return float(v)


def _within(name: str, v: Any, low: float, high: float, unit: str) -> float:
    """``v`` as a finite number within [low, high], or ``FaultError`` naming the range."""
    x = _number(name, v)
    if not low <= x <= high:
        raise FaultError(f"{name} must be within {low:g}..{high:g} {unit}, got {v!r}")
    return x


def _probability(name: str, v: Any, *, open_low: bool = False) -> float:
    x = _number(name, v)
    if not (0.0 <= x <= 1.0) or (open_low and x == 0.0):
        low = "(0" if open_low else "[0"
        raise FaultError(f"{name} must be within {low}, 1], got {v!r}")
    return x


@dataclass(frozen=True, kw_only=True)
class FaultBase:
    """What every fault has: the ``direction`` it breaks ("up", "down" or "both"), from when
    (``start_s``; None: when it is added, the channel's current simulated time) and for how
    long (``duration_s``; None: until cleared). A kind is a subclass, with its magnitudes
    (module docstring); ``kind`` is its name on the wire."""

    kind: ClassVar[str]
    direction: str = "both"
    start_s: float | None = None
    duration_s: float | None = None

    def __post_init__(self) -> None:
        if self.direction not in FAULT_DIRECTIONS:
            raise FaultError(f"unknown direction {self.direction!r} (choose one of "
                             f"{', '.join(FAULT_DIRECTIONS)})")
        if self.start_s is not None and _number("start_s", self.start_s) < 0.0:
            raise FaultError(f"start_s must be >= 0 s (simulated time starts at 0), got "
                             f"{self.start_s!r}")
        if self.duration_s is not None:
            if _number("duration_s", self.duration_s) <= 0.0:
                raise FaultError(f"duration_s must be > 0 s, got {self.duration_s!r}")
            if self.duration_s > MAX_DURATION_S:
                raise FaultError(f"duration_s must be at most {MAX_DURATION_S:g} s (a day; "
                                 f"give none for until cleared), got {self.duration_s!r}")
        self._check_magnitudes()

    def _check_magnitudes(self) -> None:
        """The kind's own bounds (``FaultError``)."""

    def check_band(self, band: Band) -> None:
        """The bounds that depend on the band (``FaultError`` if one is broken)."""

    @property
    def end_s(self) -> float:
        """When it ends (inf if until cleared); needs ``start_s``."""
        if self.start_s is None:
            raise FaultError("the fault has no start time yet")
        return math.inf if self.duration_s is None else self.start_s + self.duration_s

    def applies_to(self, direction: str) -> bool:
        return self.direction == "both" or self.direction == direction

    def active(self, now: float) -> bool:
        return self.start_s is not None and self.start_s <= now < self.end_s

    def to_dict(self) -> dict[str, Any]:
        """The kind and the fields that are set, JSON-ready (``fault_from_dict`` reads it)."""
        return {"kind": self.kind, **{f.name: getattr(self, f.name) for f in fields(self)
                                      if getattr(self, f.name) is not None}}


@dataclass(frozen=True, kw_only=True)
class Blackout(FaultBase):
    """Every packet lost."""

    kind: ClassVar[str] = "blackout"


@dataclass(frozen=True, kw_only=True)
class Degrade(FaultBase):
    """``extra_loss_db`` off the budget, ``loss_probability`` extra independent loss,
    ``extra_latency_s``; ``burst_p``/``burst_r``: a Gilbert-Elliott chain replacing the
    band's (the two go together). At least one of them."""

    kind: ClassVar[str] = "degrade"
    extra_loss_db: float = 0.0
    loss_probability: float = 0.0
    extra_latency_s: float = 0.0
    burst_p: float | None = None
    burst_r: float | None = None

    def _check_magnitudes(self) -> None:
        _within("extra_loss_db", self.extra_loss_db, 0.0, MAX_EXTRA_LOSS_DB, "dB")
        _probability("loss_probability", self.loss_probability)
        _within("extra_latency_s", self.extra_latency_s, 0.0, MAX_EXTRA_LATENCY_S, "s")
        if (self.burst_p is None) != (self.burst_r is None):
            raise FaultError("burst_p and burst_r go together (a Gilbert-Elliott chain)")
        if self.burst_p is not None:
            _probability("burst_p", self.burst_p)
            _probability("burst_r", self.burst_r, open_low=True)
        if (self.extra_loss_db == 0.0 and self.loss_probability == 0.0
                and self.extra_latency_s == 0.0 and self.burst_p is None):
            raise FaultError("a degrade fault needs extra_loss_db, loss_probability, "
                             "extra_latency_s or burst_p/burst_r")

    def bursts(self) -> GilbertElliott | None:
        if self.burst_p is None or self.burst_r is None:
            return None
        return GilbertElliott(self.burst_p, self.burst_r)


@dataclass(frozen=True, kw_only=True)
class Corrupt(FaultBase):
    """A packet corrupted with ``probability``: ``bit_flips`` bits flipped, delivered for the
    CRC to reject."""

    kind: ClassVar[str] = "corrupt"
    probability: float = 1.0
    bit_flips: int = 1

    def _check_magnitudes(self) -> None:
        _probability("probability", self.probability, open_low=True)
        b = self.bit_flips
        if isinstance(b, bool) or not isinstance(b, int) or not 1 <= b <= MAX_BIT_FLIPS:
            raise FaultError(f"bit_flips must be an integer within 1..{MAX_BIT_FLIPS}, "
                             f"got {b!r}")


@dataclass(frozen=True, kw_only=True)
class Duplicate(FaultBase):
    """A packet sent twice with ``probability``, ``delay_s`` between the copies."""

    kind: ClassVar[str] = "duplicate"
    probability: float = 1.0
    delay_s: float = 0.005

    def _check_magnitudes(self) -> None:
        _probability("probability", self.probability, open_low=True)
        _within("delay_s", self.delay_s, 0.0, MAX_EXTRA_LATENCY_S, "s")


@dataclass(frozen=True, kw_only=True)
class Reorder(FaultBase):
    """A packet held back ``delay_s`` with ``probability``."""

    kind: ClassVar[str] = "reorder"
    probability: float = 0.5
    delay_s: float = 0.1

    def _check_magnitudes(self) -> None:
        _probability("probability", self.probability, open_low=True)
        if _within("delay_s", self.delay_s, 0.0, MAX_EXTRA_LATENCY_S, "s") == 0.0:
            raise FaultError(f"delay_s must be > 0 s, got {self.delay_s!r}")


@dataclass(frozen=True, kw_only=True)
class Bandwidth(FaultBase):
    """The air rate ``bit_rate_bps`` while it lasts."""

    kind: ClassVar[str] = "bandwidth"
    bit_rate_bps: float

    def _check_magnitudes(self) -> None:
        if _number("bit_rate_bps", self.bit_rate_bps) <= 0.0:
            raise FaultError(f"bit_rate_bps must be > 0, got {self.bit_rate_bps!r}")
        if self.bit_rate_bps > MAX_BIT_RATE_BPS:
            raise FaultError(f"bit_rate_bps must be at most {MAX_BIT_RATE_BPS:g} b/s, "
                             f"got {self.bit_rate_bps!r}")

    def check_band(self, band: Band) -> None:
        """Its rate must drain the band's transmit buffer within ``MAX_DRAIN_S``."""
        low = min_bit_rate_bps(band)
        if self.bit_rate_bps < low:
            raise FaultError(
                f"bit_rate_bps must be at least {math.ceil(low)} b/s on {band.name} (its "
                f"{band.queue_bytes}-byte transmit buffer must drain within "
                f"{MAX_DRAIN_S:g} s), got {self.bit_rate_bps!r}")


Fault = Blackout | Degrade | Corrupt | Duplicate | Reorder | Bandwidth
"""A fault: one of the kinds, each a frozen dataclass (match on the type)."""
FAULT_TYPES: dict[str, type[FaultBase]] = {
    cls.kind: cls for cls in (Blackout, Degrade, Corrupt, Duplicate, Reorder, Bandwidth)}
FAULT_KINDS = tuple(FAULT_TYPES)
_COMMON = frozenset({"direction", "start_s", "duration_s"})


def make_fault(kind: str, direction: str = "both", **values: Any) -> Fault:
    """The fault of ``kind`` (a name, as the wire, the command line and a schedule give it)
    with ``values``; ``FaultError`` with the reason for an unknown kind, a magnitude the kind
    does not take, a missing one, or a value out of bounds."""
    cls = FAULT_TYPES.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise FaultError(f"unknown fault kind {kind!r} (choose one of "
                         f"{', '.join(FAULT_KINDS)})")
    takes = [f.name for f in fields(cls) if f.name not in _COMMON]
    for name, value in values.items():
        if name not in takes and name not in _COMMON and value is not None:
            raise FaultError(f"{name} does not apply to a {kind} fault ({kind} takes "
                             f"{', '.join(takes) or 'no magnitudes'})")
    given = {k: v for k, v in values.items() if v is not None or k in _COMMON}
    for f in fields(cls):
        if f.name not in given and f.default is MISSING and f.default_factory is MISSING:
            raise FaultError(f"a {kind} fault needs {f.name}")
    return cls(direction=direction, **given)  # type: ignore[return-value]


def fault_from_dict(data: Mapping[str, Any]) -> Fault:
    """A fault from JSON-like data (``to_dict``'s); unknown keys and wrong types are refused
    with the reason."""
    if not isinstance(data, Mapping):
        raise FaultError(f"a fault must be an object of fields, got {type(data).__name__}")
    names = {"kind"} | _COMMON | {f.name for cls in FAULT_TYPES.values() for f in fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise FaultError(f"unknown fault field(s) {', '.join(map(repr, unknown))} "
                         f"(fields: {', '.join(sorted(names))})")
    if "kind" not in data:
        raise FaultError("a fault needs a kind")
    kw = {k: v for k, v in data.items() if k != "kind"}
    if "bit_flips" in kw and isinstance(kw["bit_flips"], float) and kw["bit_flips"].is_integer():
        kw["bit_flips"] = int(kw["bit_flips"])  # JSON numbers may come back as floats
    return make_fault(data["kind"], **kw)


@dataclass(frozen=True)
class Effects:
    """What the active faults do to one direction, folded together."""

    blackout: bool = False
    extra_loss_db: float = 0.0
    loss_probability: float = 0.0
    extra_latency_s: float = 0.0
    bursts: GilbertElliott | None = None
    corrupt_probability: float = 0.0
    bit_flips: int = 0
    duplicate_probability: float = 0.0
    duplicate_delay_s: float = 0.0
    reorder_probability: float = 0.0
    reorder_delay_s: float = 0.0
    bit_rate_bps: float | None = None


NO_EFFECTS = Effects()


def fold(faults: list[Fault], direction: str) -> Effects:
    """Combine the faults (assumed active) that apply to ``direction``.

    Independent probabilities combine as 1 − ∏(1 − p); losses and latencies add (up to their
    single-fault bounds); the lowest bit rate wins; the latest-added burst chain wins.
    """
    fx: dict[str, Any] = {}
    keep_lp = keep_c = keep_d = keep_r = 1.0
    for f in faults:
        if not f.applies_to(direction):
            continue
        match f:
            case Blackout():
                fx["blackout"] = True
            case Degrade():
                fx["extra_loss_db"] = fx.get("extra_loss_db", 0.0) + f.extra_loss_db
                keep_lp *= 1.0 - f.loss_probability
                fx["extra_latency_s"] = fx.get("extra_latency_s", 0.0) + f.extra_latency_s
                if f.burst_p is not None:
                    fx["bursts"] = f.bursts()
            case Corrupt():
                keep_c *= 1.0 - f.probability
                fx["bit_flips"] = max(fx.get("bit_flips", 0), f.bit_flips)
            case Duplicate():
                keep_d *= 1.0 - f.probability
                fx["duplicate_delay_s"] = max(fx.get("duplicate_delay_s", 0.0), f.delay_s)
            case Reorder():
                keep_r *= 1.0 - f.probability
                fx["reorder_delay_s"] = max(fx.get("reorder_delay_s", 0.0), f.delay_s)
            case Bandwidth():
                rate = fx.get("bit_rate_bps")
                fx["bit_rate_bps"] = (f.bit_rate_bps if rate is None
                                      else min(rate, f.bit_rate_bps))
    if not fx and keep_lp == keep_c == keep_d == keep_r == 1.0:
        return NO_EFFECTS
    if fx.get("extra_latency_s", 0.0) > MAX_EXTRA_LATENCY_S:
        fx["extra_latency_s"] = MAX_EXTRA_LATENCY_S  # the aftermath bound holds for the sum
    if fx.get("extra_loss_db", 0.0) > MAX_EXTRA_LOSS_DB:
        fx["extra_loss_db"] = MAX_EXTRA_LOSS_DB
    return Effects(loss_probability=1.0 - keep_lp, corrupt_probability=1.0 - keep_c,
                   duplicate_probability=1.0 - keep_d, reorder_probability=1.0 - keep_r, **fx)


class FaultSet:
    """A channel's faults, each with an id. Ended faults are dropped as time passes."""

    def __init__(self) -> None:
        self._faults: dict[int, Fault] = {}
        self._next_id = 1
        self.version = 0  # bumps on every change, so users can cache what they fold

    def check(self, faults: list[Fault], now: float) -> None:
        """``FaultError`` if adding ``faults`` at ``now`` would break a bound: each must start
        within ``MAX_LEAD_S`` and not be over already, and the set must stay within
        ``MAX_FAULTS_PER_CHANNEL``. Nothing is changed either way."""
        _number("now", now)
        for fault in faults:
            if not isinstance(fault, FaultBase):
                raise FaultError(f"expected a Fault, got {type(fault).__name__}")
            start = now if fault.start_s is None else fault.start_s
            if start > now + MAX_LEAD_S:
                raise FaultError(f"the {fault.kind} fault would start at {start:g} s, more than "
                                 f"{MAX_LEAD_S:g} s after now ({now:g} s)")
            end = math.inf if fault.duration_s is None else start + fault.duration_s
            if end <= now:
                raise FaultError(f"the {fault.kind} fault ended at {end:g} s, before now "
                                 f"({now:g} s)")
        held = sum(1 for f in self._faults.values() if f.end_s > now)
        if held + len(faults) > MAX_FAULTS_PER_CHANNEL:
            raise FaultError(f"a link holds at most {MAX_FAULTS_PER_CHANNEL} faults, active and "
                             f"pending ({held} now, {len(faults)} more asked): clear some first")

    def add(self, fault: Fault, now: float) -> int:
        """Add ``fault`` (starting at ``now`` if it has no start); returns its id. Refused
        (``FaultError``) past the bounds of ``check``."""
        self.check([fault], now)
        if fault.start_s is None:
            fault = replace(fault, start_s=now)
        self.prune(now)
        fid = self._next_id
        self._next_id += 1
        self._faults[fid] = fault
        self.version += 1
        return fid

    def remove(self, fault_id: int) -> bool:
        """Remove one fault; False if there was none with that id."""
        if self._faults.pop(fault_id, None) is None:
            return False
        self.version += 1
        return True

    def clear(self, kind: str | None = None, direction: str | None = None) -> int:
        """Remove the faults of ``kind`` (all if None) on ``direction`` (a fault on "both" is
        removed by any direction); returns how many."""
        if kind is not None and kind not in FAULT_KINDS:
            raise FaultError(f"unknown fault kind {kind!r} (choose one of "
                             f"{', '.join(FAULT_KINDS)})")
        if direction is not None and direction not in FAULT_DIRECTIONS:
            raise FaultError(f"unknown direction {direction!r} (choose one of "
                             f"{', '.join(FAULT_DIRECTIONS)})")
        gone = [fid for fid, f in self._faults.items()
                if (kind is None or f.kind == kind)
                and (direction is None or direction == "both" or f.applies_to(direction))]
        for fid in gone:
            del self._faults[fid]
        if gone:
            self.version += 1
        return len(gone)

    def prune(self, now: float) -> None:
        gone = [fid for fid, f in self._faults.items() if f.end_s <= now]
        for fid in gone:
            del self._faults[fid]
        if gone:
            self.version += 1

    def items(self) -> list[tuple[int, Fault]]:
        """Every fault not yet ended (pending ones too), with its id."""
        return list(self._faults.items())

    def active(self, now: float) -> list[Fault]:
        return [f for f in self._faults.values() if f.active(now)]

    def window(self, now: float) -> tuple[float, float]:
        """The interval around ``now`` in which the active set does not change."""
        lo, hi = -math.inf, math.inf
        for f in self._faults.values():
            assert f.start_s is not None
            for t in (f.start_s, f.end_s):
                if t <= now:
                    lo = max(lo, t)
                else:
                    hi = min(hi, t)
        return lo, hi


class _HasFaults(Protocol):
    now: float

    def add_fault(self, fault: Fault, now: float | None = None) -> int: ...

    def remove_fault(self, fault_id: int) -> bool: ...


#: What the context managers below take: a channel, or channels by band.
FaultTarget = _HasFaults | Mapping[str, _HasFaults]


def _resolve(target: FaultTarget, band: str | None) -> _HasFaults:
    # (a channel is no Mapping, so the order of the two tests does not matter)
    if isinstance(target, Mapping):
        if band is None:
            raise FaultError(f"name the band (one of {', '.join(map(str, target))})")
        if band not in target:
            raise FaultError(f"no channel for band {band!r} (have {', '.join(map(str, target))})")
        return target[band]
    if hasattr(target, "add_fault"):
        return target
    raise FaultError(f"cannot inject faults into a {type(target).__name__}")


@contextmanager
def injected(target: FaultTarget, fault: Fault, band: str | None = None) -> Iterator[int]:
    """Hold ``fault`` on a channel (or ``target[band]``) for the ``with`` block.

    It starts at the channel's current simulated time (unless it has a start) and is removed
    on leaving the block, if it has not ended by then.
    """
    ch = _resolve(target, band)
    fid = ch.add_fault(fault)
    try:
        yield fid
    finally:
        ch.remove_fault(fid)


def blackout(target: FaultTarget, band: str | None = None, *, seconds: float | None = None,
             direction: str = "both") -> AbstractContextManager[int]:
    """``with blackout(channels, "2g4", seconds=5): ...``: nothing gets through."""
    return injected(target, make_fault("blackout", direction, duration_s=seconds), band)


def degrade(target: FaultTarget, band: str | None = None, *, seconds: float | None = None,
            direction: str = "both", **magnitudes: Any) -> AbstractContextManager[int]:
    """``with degrade(ch, extra_loss_db=10): ...``."""
    return injected(target, make_fault("degrade", direction, duration_s=seconds, **magnitudes),
                    band)


def corrupt(target: FaultTarget, band: str | None = None, *, seconds: float | None = None,
            direction: str = "both", **magnitudes: Any) -> AbstractContextManager[int]:
    return injected(target, make_fault("corrupt", direction, duration_s=seconds, **magnitudes),
                    band)


def duplicate(target: FaultTarget, band: str | None = None, *, seconds: float | None = None,
              direction: str = "both", **magnitudes: Any) -> AbstractContextManager[int]:
    return injected(target, make_fault("duplicate", direction, duration_s=seconds, **magnitudes),
                    band)


def reorder(target: FaultTarget, band: str | None = None, *, seconds: float | None = None,
            direction: str = "both", **magnitudes: Any) -> AbstractContextManager[int]:
    return injected(target, make_fault("reorder", direction, duration_s=seconds, **magnitudes),
                    band)


def bandwidth(target: FaultTarget, band: str | None = None, *, bit_rate_bps: float,
              seconds: float | None = None, direction: str = "both") -> AbstractContextManager[int]:
    return injected(target, make_fault("bandwidth", direction, duration_s=seconds,
                                  bit_rate_bps=bit_rate_bps), band)
