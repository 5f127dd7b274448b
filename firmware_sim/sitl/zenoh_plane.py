"""The SITL's simulation plane over zenoh (docs/design.md, Simulation plane).

- ``amphib/<sysid>/truth``: ``Sitl.truth()`` (JSON) at ``truth_rate_hz`` of simulated time;
- ``amphib/<sysid>/link/<band>/state``: ``BandChannel.link_state()`` at ``link_rate_hz``;
- ``amphib/<sysid>/alive``: a liveliness token, held while the SITL runs;
- ``amphib/<sysid>/link/<band>/fault``: a queryable to inject, list and clear faults.

zenoh calls the queryable on its own threads. The callback only puts the query on a queue;
``service(now)``, called from the simulation loop, drains it, applies each request to the
channel and then replies, so the channels are only ever touched by the simulation thread and
a reply says what is active after the change. Publishing happens in ``service`` too, and only
builds the JSON when someone is subscribed.

Whoever reaches the plane may send anything, so nothing they send can stop the vehicle: a
payload over ``MAX_REQUEST_BYTES`` is refused on zenoh's thread without being queued, the
queue holds at most ``MAX_QUEUED_QUERIES`` (more are refused at once: "busy"), ``service``
answers at most ``MAX_ANSWERS_PER_SERVICE`` per call (a flood cannot stall a simulation
step), and a request that still raises is logged as an internal error and refused, never
propagated. Every refusal is one line (``MAX_REASON_CHARS`` at most).

Fault requests (the query's payload, JSON; times are simulated seconds):

| request | does |
| --- | --- |
| (no payload) or ``{"op": "list"}`` | the faults and the live link state |
| ``{"op": "inject", "fault": F}`` / ``{"op": "inject", "faults": [F, ...]}`` | add, all or none |
| a bare fault ``F`` or a list ``[F, ...]`` | the same as inject |
| ``{"op": "schedule", "schedule": [{"after_s": T, "fault": F}, ...]}`` | each starts T s from now |
| ``{"op": "clear"}`` (+ ``"kind"``, ``"direction"``, or ``"id"`` / ``"ids"``) | remove faults |

``F`` is what ``link_models.faults.fault_from_dict`` takes (``kind``, ``direction``,
``duration_s``, ``start_s`` absolute, magnitudes). The selector's parameters may carry ``op``,
``kind``, ``direction`` and ``id`` instead when there is no payload
(``amphib/1/link/2g4/fault?op=clear;kind=blackout``).

The reply (``ok`` reply, JSON): ``{"ok": true, "sysid", "band", "op", "time_s", "added":
[ids], "removed": n, "active": [...], "pending": [...]}``, each fault its ``to_dict()``
with its ``id`` and ``end_s``; a list also carries ``link`` (the link state). A refused
request gets an error reply ``{"ok": false, "error": reason, ...}`` with the unchanged
``active`` list: nothing is half-applied. A pattern over the bands (``link/*/fault``) may only
list: each band replies.
"""

from __future__ import annotations

import contextlib
import json
import queue
from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import zenoh

from firmware_sim.sitl.fault_requests import (
    MAX_REQUEST_BYTES,
    apply_request,
    fault_report,
    parse_request,
)
from link_models.channel import BandChannel
from link_models.faults import FaultError
from link_models.zenoh_session import (
    PlaneAuth,
    alive_key,
    fault_key,
    link_state_key,
    open_session,
    truth_key,
)

# zenoh's stubs (1.x) leave close(), drop() and undeclare() unannotated, type a publisher's
# matching_status as a bool (it is a MatchingStatus) and Parameters.__iter__ as returning a
# list (it returns an iterator): the ignores below are those, and only those.

MAX_QUEUED_QUERIES = 64
MAX_ANSWERS_PER_SERVICE = 16  # x 100 services a simulated second: far above any real use
MAX_REASON_CHARS = 240


def one_line(text: str, limit: int = MAX_REASON_CHARS) -> str:
    """``text`` as one line of at most ``limit`` characters (a refusal quotes the sender's
    own input back, which may be long or hold newlines)."""
    line = " ".join(text.split())
    return line if len(line) <= limit else line[:limit - 1] + "…"


def _is_pattern(key: str) -> bool:
    return "*" in key or "$" in key


class _VehicleConfig(Protocol):
    @property
    def sysid(self) -> int: ...


class PlaneVehicle(Protocol):
    """What the plane reads of its vehicle (a ``Sitl``); a ``log(line)`` method is used when
    there is one."""

    @property
    def config(self) -> _VehicleConfig: ...

    @property
    def channels(self) -> Mapping[str, BandChannel]: ...

    def truth(self) -> dict[str, Any]: ...


class ZenohPlane:
    """The simulation plane of one ``Sitl`` on an open zenoh session (see the module
    docstring). Call ``service(now)`` from the simulation loop; ``close()`` at the end."""

    def __init__(self, sitl: PlaneVehicle, session: zenoh.Session, *,
                 truth_rate_hz: float = 10.0, link_rate_hz: float = 2.0,
                 owns_session: bool = False) -> None:
        if not (truth_rate_hz > 0.0 and link_rate_hz > 0.0):
            raise ValueError("publication rates must be > 0 Hz")
        self.sitl = sitl
        self._log = getattr(sitl, "log", None) or (lambda _line: None)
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
    def open(cls, sitl: PlaneVehicle, listen: Sequence[str], connect: Sequence[str] = (),
             auth: PlaneAuth | None = None, **kwargs: Any) -> ZenohPlane:
        """Open a session (``link_models.zenoh_session``: only where told, with ``auth``'s
        credentials and access control) and the plane on it. Raises ``zenoh.ZError`` if zenoh
        refuses (a listen port in use), ``PlaneConfigError`` for unusable credentials.

        The session is a router: the tools that connect to this SITL (``amphib-link``, the
        ground station, a test) have no listeners of their own, so peers could not reach
        each other; through a router the ground station's ``amphib/gcs/...`` reaches them."""
        session = open_session(listen=list(listen), connect=list(connect), mode="router",
                               auth=auth)
        try:
            return cls(sitl, session, owns_session=True, **kwargs)
        except BaseException:
            session.close()  # type: ignore[no-untyped-call]
            raise

    # -- zenoh's threads -------------------------------------------------------------------
    def _on_query(self, query: zenoh.Query) -> None:
        # Never touch the simulation from here: hand the query to the simulation thread, but
        # refuse at once what it would refuse anyway, so a flood costs no simulation time and
        # the queue stays bounded. Nothing may end zenoh's thread: a query that breaks here
        # times out at its sender instead.
        with contextlib.suppress(Exception):
            self._admit(query)

    def _admit(self, query: zenoh.Query) -> None:
        size = 0 if query.payload is None else len(query.payload)
        if size > MAX_REQUEST_BYTES:
            reason = f"the request is {size} bytes (at most {MAX_REQUEST_BYTES})"
        elif self._requests.qsize() >= MAX_QUEUED_QUERIES:
            reason = f"busy: {MAX_QUEUED_QUERIES} requests are waiting; ask again"
        else:
            self._requests.put(query)
            return
        self.refused += 1
        query.reply_err(json.dumps({"ok": False, "sysid": self.sysid, "error": reason}))
        query.drop()  # type: ignore[no-untyped-call]

    # -- the simulation thread -------------------------------------------------------------
    def service(self, now: float) -> None:
        """Answer the fault requests that arrived (up to ``MAX_ANSWERS_PER_SERVICE``; the rest
        wait for the next call), then publish what is due."""
        for _ in range(MAX_ANSWERS_PER_SERVICE):
            try:
                query = self._requests.get_nowait()
            except queue.Empty:
                break
            try:
                self._answer(query, now)
            except Exception as exc:  # a bug must not stop the vehicle: say so, refuse
                self._log(f"internal error answering a fault request: "
                          f"{type(exc).__name__}: {one_line(str(exc))}")
                self._refuse_quietly(query, "internal error; nothing applied")
            finally:
                query.drop()  # type: ignore[no-untyped-call]
        if now >= self._next_truth:
            self._next_truth = max(self._next_truth + self._truth_period, now)
            if self._truth_pub.matching_status.matching:  # type: ignore[attr-defined]
                self._truth_pub.put(json.dumps(self.sitl.truth()))
        if now >= self._next_link:
            self._next_link = max(self._next_link + self._link_period, now)
            for band, pub in self._link_pubs.items():
                if pub.matching_status.matching:  # type: ignore[attr-defined]
                    state = self.channels[band].link_state(now)
                    state["sysid"] = self.sysid
                    pub.put(json.dumps(state))

    def _refuse(self, query: zenoh.Query, reason: str, **extra: Any) -> None:
        self.refused += 1
        body = {"ok": False, "sysid": self.sysid, "error": one_line(reason), **extra}
        query.reply_err(json.dumps(body))

    def _refuse_quietly(self, query: zenoh.Query, reason: str) -> None:
        # The query may be the broken part: then it times out at the caller instead.
        with contextlib.suppress(Exception):
            self._refuse(query, reason)

    def _answer(self, query: zenoh.Query, now: float) -> None:
        key = str(query.key_expr)
        payload = query.payload.to_bytes() if query.payload is not None else b""
        try:
            params = {k: v for k, v in query.parameters}  # type: ignore[attr-defined]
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
            for band, each in self.channels.items():
                reply_key = fault_key(self.sysid, band)
                if ke.intersects(zenoh.KeyExpr(reply_key)):
                    body = {"sysid": self.sysid, "band": band,
                            **apply_request(each, request, now)}
                    query.reply(reply_key, json.dumps(body))
            self.answered += 1
            return
        parts = key.split("/")
        band = parts[3] if len(parts) == 5 else key
        channel = self.channels.get(band)
        if channel is None:
            band = one_line(band, 40)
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
        self._queryable.undeclare()  # type: ignore[no-untyped-call]
        while True:
            try:
                query = self._requests.get_nowait()
            except queue.Empty:
                break
            try:
                self._refuse_quietly(query, "the SITL is stopping")
            finally:
                query.drop()  # type: ignore[no-untyped-call]
        self._token.undeclare()  # type: ignore[no-untyped-call]
        if self._owns_session:
            self.session.close()  # type: ignore[no-untyped-call]
