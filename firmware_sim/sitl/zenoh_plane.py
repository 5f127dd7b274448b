"""The SITL's simulation plane over zenoh (DESIGN.md §5).

- ``amphib/<sysid>/truth``: ``Sitl.truth()`` (JSON) at ``truth_rate_hz`` of simulated time;
- ``amphib/<sysid>/link/<band>/state``: ``BandChannel.link_state()`` at ``link_rate_hz``;
- ``amphib/<sysid>/alive``: a liveliness token, held while the SITL runs;
- ``amphib/<sysid>/link/<band>/fault``: a queryable to inject, list and clear faults.

zenoh calls the queryable on its own threads. The callback only puts the query on a queue;
``service(now)``, called from the simulation loop, drains it, applies each request to the
channel and then replies, so the channels are only ever touched by the simulation thread and
a reply says what is active after the change. Publishing happens in ``service`` too, and only
builds the JSON when someone is subscribed.

Fault requests (the query's payload, JSON; times are simulated seconds):

| request | does |
| --- | --- |
| (no payload) or ``{"op": "list"}`` | the faults and the live link state |
| ``{"op": "inject", "fault": F}`` / ``{"op": "inject", "faults": [F, ...]}`` | add, all or none |
| a bare fault ``F`` or a list ``[F, ...]`` | the same as inject |
| ``{"op": "schedule", "schedule": [{"after_s": T, "fault": F}, ...]}`` | each starts T s from now |
| ``{"op": "clear"}`` (+ ``"kind"``, ``"direction"``, or ``"id"`` / ``"ids"``) | remove faults |

``F`` is what ``link_models.faults.Fault.from_dict`` takes (``kind``, ``direction``,
``duration_s``, ``start_s`` absolute, magnitudes). The selector's parameters may carry ``op``,
``kind``, ``direction`` and ``id`` instead when there is no payload
(``amphib/1/link/2g4/fault?op=clear;kind=blackout``).

The reply (``ok`` reply, JSON): ``{"ok": true, "sysid", "band", "op", "time_s", "added":
[ids], "removed": n, "active": [...], "pending": [...]}``, each fault a ``Fault.to_dict()``
with its ``id`` and ``end_s``; a list also carries ``link`` (the link state). A refused
request gets an error reply ``{"ok": false, "error": reason, ...}`` with the unchanged
``active`` list: nothing is half-applied. A pattern over the bands (``link/*/fault``) may only
list: each band replies.
"""

from __future__ import annotations

import json
import math
import queue
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import zenoh

from link_models.channel import BandChannel
from link_models.faults import FAULT_DIRECTIONS, FAULT_KINDS, Fault, FaultError
from link_models.zenoh_session import (
    alive_key,
    fault_key,
    link_state_key,
    open_session,
    truth_key,
)

OPS = ("inject", "schedule", "list", "clear")
_ENVELOPE = {"op", "fault", "faults", "schedule", "kind", "direction", "id", "ids"}
MAX_FAULTS_PER_REQUEST = 256


@dataclass(frozen=True)
class FaultRequest:
    """A parsed, validated fault request (nothing applied yet)."""

    op: str
    faults: tuple[tuple[Fault, float | None], ...] = ()  # (fault, after_s or None)
    kind: str | None = None
    direction: str | None = None
    ids: tuple[int, ...] | None = None


def _fault_list(value: Any, what: str) -> list[Fault]:
    if isinstance(value, Mapping):
        value = [value]
    if not isinstance(value, list) or not value:
        raise FaultError(f"{what} must be a fault object or a non-empty list of them")
    if len(value) > MAX_FAULTS_PER_REQUEST:
        raise FaultError(f"at most {MAX_FAULTS_PER_REQUEST} faults per request")
    out = []
    for i, item in enumerate(value):
        try:
            out.append(Fault.from_dict(item))
        except (FaultError, TypeError) as exc:
            raise FaultError(f"{what}[{i}]: {exc}") from None
    return out


def _schedule(value: Any) -> list[tuple[Fault, float]]:
    if not isinstance(value, list) or not value:
        raise FaultError("schedule must be a non-empty list of {\"after_s\": T, \"fault\": F}")
    if len(value) > MAX_FAULTS_PER_REQUEST:
        raise FaultError(f"at most {MAX_FAULTS_PER_REQUEST} faults per request")
    out = []
    for i, entry in enumerate(value):
        if not isinstance(entry, Mapping) or set(entry) - {"after_s", "fault"} \
                or "fault" not in entry:
            raise FaultError(f"schedule[{i}] must be {{\"after_s\": T, \"fault\": F}}")
        after = entry.get("after_s", 0.0)
        if isinstance(after, bool) or not isinstance(after, (int, float)) \
                or not math.isfinite(after) or after < 0.0:
            raise FaultError(f"schedule[{i}].after_s must be a number >= 0 s, got {after!r}")
        try:
            fault = Fault.from_dict(entry["fault"])
        except (FaultError, TypeError) as exc:
            raise FaultError(f"schedule[{i}].fault: {exc}") from None
        if fault.start_s is not None:
            raise FaultError(f"schedule[{i}].fault: give after_s, not start_s, in a schedule")
        out.append((fault, float(after)))
    return out


def _ids(body: Mapping[str, Any]) -> tuple[int, ...] | None:
    if "id" in body and "ids" in body:
        raise FaultError("give id or ids, not both")
    raw = [body["id"]] if "id" in body else body.get("ids")
    if raw is None:
        return None
    if not isinstance(raw, list) or not raw:
        raise FaultError("ids must be a non-empty list of fault ids")
    for v in raw:
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise FaultError(f"a fault id is an integer >= 1, got {v!r}")
    return tuple(raw)


def parse_request(payload: bytes, parameters: Mapping[str, str] | None = None) -> FaultRequest:
    """The request in a query's payload (or its selector parameters); ``FaultError`` with
    the reason if it is malformed."""
    text = payload.decode("utf-8", "replace").strip() if payload else ""
    if not text:
        body: Any = dict(parameters or {})
        if "id" in body:
            try:
                body["id"] = int(body["id"])
            except ValueError:
                raise FaultError(f"a fault id is an integer >= 1, got {body['id']!r}") from None
        body.setdefault("op", "list")
        if body["op"] in ("inject", "schedule"):
            raise FaultError(f"{body['op']} needs the faults as a JSON payload")
    else:
        try:
            body = json.loads(text)
        except ValueError as exc:
            raise FaultError(f"the request is not JSON: {exc}") from None
    if isinstance(body, list):
        return FaultRequest("inject", tuple((f, None) for f in _fault_list(body, "faults")))
    if not isinstance(body, Mapping):
        raise FaultError(f"the request must be a JSON object or list, got {type(body).__name__}")
    if "op" not in body and "kind" in body:
        return FaultRequest("inject", ((Fault.from_dict(body), None),))
    op = body.get("op")
    if op not in OPS:
        raise FaultError(f"unknown op {op!r} (choose one of {', '.join(OPS)})")
    unknown = sorted(set(body) - _ENVELOPE)
    if unknown:
        raise FaultError(f"unknown request field(s) {', '.join(map(repr, unknown))}")
    allowed = {"inject": {"op", "fault", "faults"}, "schedule": {"op", "schedule"},
               "list": {"op"}, "clear": {"op", "kind", "direction", "id", "ids"}}[op]
    extra = sorted(set(body) - allowed)
    if extra:
        raise FaultError(f"{', '.join(map(repr, extra))} do(es) not belong in a {op} request")
    if op == "inject":
        if ("fault" in body) == ("faults" in body):
            raise FaultError("an inject request needs fault (one) or faults (a list)")
        faults = _fault_list(body.get("fault", body.get("faults")),
                             "fault" if "fault" in body else "faults")
        return FaultRequest("inject", tuple((f, None) for f in faults))
    if op == "schedule":
        if "schedule" not in body:
            raise FaultError("a schedule request needs schedule: [{\"after_s\": T, "
                             "\"fault\": F}, ...]")
        return FaultRequest("schedule", tuple(_schedule(body["schedule"])))
    if op == "list":
        return FaultRequest("list")
    kind, direction = body.get("kind"), body.get("direction")
    if kind is not None and kind not in FAULT_KINDS:
        raise FaultError(f"unknown fault kind {kind!r} (choose one of {', '.join(FAULT_KINDS)})")
    if direction is not None and direction not in FAULT_DIRECTIONS:
        raise FaultError(f"unknown direction {direction!r} (choose one of "
                         f"{', '.join(FAULT_DIRECTIONS)})")
    ids = _ids(body)
    if ids is not None and (kind is not None or direction is not None):
        raise FaultError("clear by ids, or by kind/direction, not both")
    return FaultRequest("clear", kind=kind, direction=direction, ids=ids)


def fault_report(channel: BandChannel, now: float) -> dict[str, Any]:
    """The channel's faults now: ``active`` and ``pending`` (scheduled later), with ids."""
    channel.faults.prune(now)
    active, pending = [], []
    for fid, fault in sorted(channel.faults.items()):
        row = {"id": fid, **fault.to_dict()}
        end = fault.end_s
        row["end_s"] = None if math.isinf(end) else end
        (active if fault.active(now) else pending).append(row)
    return {"time_s": round(now, 6), "active": active, "pending": pending}


def apply_request(channel: BandChannel, request: FaultRequest, now: float) -> dict[str, Any]:
    """Apply ``request`` to ``channel`` at simulated time ``now``, all or nothing; the reply
    body. ``FaultError`` (nothing changed) if it cannot be applied."""
    added: list[int] = []
    removed = 0
    if request.op in ("inject", "schedule"):
        faults = [f if after is None else replace(f, start_s=now + after)
                  for f, after in request.faults]
        added = channel.add_faults(faults, now)
    elif request.op == "clear":
        if request.ids is not None:
            have = {fid for fid, _ in channel.faults.items()}
            missing = [i for i in request.ids if i not in have]
            if missing:
                raise FaultError(f"no fault with id {', '.join(map(str, missing))} on "
                                 f"{channel.band.name} (have {sorted(have) or 'none'})")
            removed = sum(channel.remove_fault(i) for i in request.ids)
        else:
            removed = channel.clear_faults(request.kind, request.direction)
    body: dict[str, Any] = {"ok": True, "op": request.op, "added": added, "removed": removed}
    body.update(fault_report(channel, now))
    if request.op == "list":
        body["link"] = channel.link_state(now)
    return body


def _is_pattern(key: str) -> bool:
    return "*" in key or "$" in key


class ZenohPlane:
    """The simulation plane of one ``Sitl`` on an open zenoh session (see the module
    docstring). Call ``service(now)`` from the simulation loop; ``close()`` at the end."""

    def __init__(self, sitl: Any, session: zenoh.Session, *, truth_rate_hz: float = 10.0,
                 link_rate_hz: float = 2.0, owns_session: bool = False) -> None:
        if not (truth_rate_hz > 0.0 and link_rate_hz > 0.0):
            raise ValueError("publication rates must be > 0 Hz")
        self.sitl = sitl
        self.session = session
        self.sysid: int = sitl.config.sysid
        self.channels: dict[str, BandChannel] = dict(sitl.channels)
        self._owns_session = owns_session
        self._truth_period = 1.0 / truth_rate_hz
        self._link_period = 1.0 / link_rate_hz
        self._next_truth = 0.0
        self._next_link = 0.0
        self._requests: queue.SimpleQueue[zenoh.Query] = queue.SimpleQueue()
        self.answered = 0
        self.refused = 0
        self._closed = False
        self._truth_pub = session.declare_publisher(truth_key(self.sysid))
        self._link_pubs = {band: session.declare_publisher(link_state_key(self.sysid, band))
                           for band in self.channels}
        self._token = session.liveliness().declare_token(alive_key(self.sysid))
        # One queryable over every band name, so an unknown band is answered (refused) too.
        self._queryable = session.declare_queryable(f"amphib/{self.sysid}/link/*/fault",
                                                    self._on_query)

    @classmethod
    def open(cls, sitl: Any, listen: Sequence[str], connect: Sequence[str] = (),
             **kwargs: Any) -> ZenohPlane:
        """Open a loopback-only session (``link_models.zenoh_session``) and the plane on it.
        Raises ``zenoh.ZError`` if zenoh refuses (a listen port in use).

        The session is a router: the tools that connect to this SITL (``amphib-link``, the
        ground station, a test) have no listeners of their own, so peers could not reach
        each other; through a router the ground station's ``amphib/gcs/...`` reaches them."""
        session = open_session(listen=list(listen), connect=list(connect), mode="router")
        try:
            return cls(sitl, session, owns_session=True, **kwargs)
        except BaseException:
            session.close()
            raise

    # -- zenoh's threads -------------------------------------------------------------------
    def _on_query(self, query: zenoh.Query) -> None:
        # Never touch the simulation from here: hand the query to the simulation thread.
        self._requests.put(query)

    # -- the simulation thread -------------------------------------------------------------
    def service(self, now: float) -> None:
        """Answer the fault requests that arrived, then publish what is due."""
        while True:
            try:
                query = self._requests.get_nowait()
            except queue.Empty:
                break
            try:
                self._answer(query, now)
            finally:
                query.drop()
        if now >= self._next_truth:
            self._next_truth = max(self._next_truth + self._truth_period, now)
            if self._truth_pub.matching_status.matching:
                self._truth_pub.put(json.dumps(self.sitl.truth()))
        if now >= self._next_link:
            self._next_link = max(self._next_link + self._link_period, now)
            for band, pub in self._link_pubs.items():
                if pub.matching_status.matching:
                    state = self.channels[band].link_state(now)
                    state["sysid"] = self.sysid
                    pub.put(json.dumps(state))

    def _refuse(self, query: zenoh.Query, reason: str, **extra: Any) -> None:
        self.refused += 1
        body = {"ok": False, "sysid": self.sysid, "error": reason, **extra}
        query.reply_err(json.dumps(body))

    def _answer(self, query: zenoh.Query, now: float) -> None:
        key = str(query.key_expr)
        payload = query.payload.to_bytes() if query.payload is not None else b""
        try:
            params = {k: v for k, v in query.parameters}
        except Exception:  # parameters zenoh could not split: treat as none
            params = {}
        try:
            request = parse_request(payload, params)
        except (FaultError, TypeError) as exc:
            self._refuse(query, str(exc), time_s=now)
            return
        if _is_pattern(key):
            if request.op != "list":
                self._refuse(query, f"{request.op} needs one band, not the pattern {key!r} "
                             f"(bands: {', '.join(self.channels)})", time_s=now)
                return
            ke = zenoh.KeyExpr(key)
            for band, channel in self.channels.items():
                reply_key = fault_key(self.sysid, band)
                if ke.intersects(zenoh.KeyExpr(reply_key)):
                    body = {"sysid": self.sysid, "band": band,
                            **apply_request(channel, request, now)}
                    query.reply(reply_key, json.dumps(body))
            self.answered += 1
            return
        parts = key.split("/")
        band = parts[3] if len(parts) == 5 else key
        channel = self.channels.get(band)
        if channel is None:
            self._refuse(query, f"unknown band {band!r} (bands: {', '.join(self.channels)})",
                         band=band, time_s=now)
            return
        try:
            body = apply_request(channel, request, now)
        except (FaultError, ValueError) as exc:
            self._refuse(query, str(exc), band=band, op=request.op,
                         **fault_report(channel, now))
            return
        self.answered += 1
        query.reply(key, json.dumps({"sysid": self.sysid, "band": band, **body}))

    def close(self) -> None:
        """Refuse what is still queued, withdraw the token and close an owned session."""
        if self._closed:
            return
        self._closed = True
        self._queryable.undeclare()
        while True:
            try:
                query = self._requests.get_nowait()
            except queue.Empty:
                break
            try:
                self._refuse(query, "the SITL is stopping")
            finally:
                query.drop()
        self._token.undeclare()
        if self._owns_session:
            self.session.close()
