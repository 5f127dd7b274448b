"""Fault requests to a SITL's radio channels, sans-IO: parse one (JSON, as the zenoh
queryable ``amphib/<sysid>/link/<band>/fault`` takes it), apply it to a ``BandChannel`` at a
simulated time, all or nothing, and report. The zenoh plane (``zenoh_plane.py``) answers its
queries with these; ``LocalFaultClient`` gives the same requests to a SITL in the same process
(lockstep), behind the same API as the zenoh ``FaultClient``. The request table is in
``zenoh_plane.py``'s docstring.

A request comes from whoever reached the plane, so it is bounded before it is parsed
(``MAX_REQUEST_BYTES``, ``MAX_REQUEST_DEPTH``: ``link_models.plane_json``), every field is
checked, and a refusal is a ``FaultError`` whose message is the one line the reply carries.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any

from link_models.channel import BandChannel
from link_models.faults import (
    FAULT_DIRECTIONS,
    FAULT_KINDS,
    MAX_FAULTS_PER_CHANNEL,
    MAX_LEAD_S,
    Fault,
    FaultError,
    fault_from_dict,
)
from link_models.plane_json import PayloadError, loads_bounded
from link_models.zenoh_session import FaultRefusedError, FaultRequester

OPS = ("inject", "schedule", "list", "clear")
_ENVELOPE = {"op", "fault", "faults", "schedule", "kind", "direction", "id", "ids"}
MAX_FAULTS_PER_REQUEST = MAX_FAULTS_PER_CHANNEL  # a request cannot add more than a link holds
MAX_REQUEST_BYTES = 32 * 1024
"""A full request (64 faults with every field, pretty-printed) is under 27 kB."""
MAX_REQUEST_DEPTH = 4
"""The deepest valid request, a schedule: {"schedule": [{"fault": {...}}]}."""
MAX_PARAMETERS = 8
MAX_PARAMETER_CHARS = 64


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
            out.append(fault_from_dict(item))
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
        if after > MAX_LEAD_S:
            raise FaultError(f"schedule[{i}].after_s must be at most {MAX_LEAD_S:g} s, "
                             f"got {after!r}")
        try:
            fault = fault_from_dict(entry["fault"])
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


def _parameters_body(parameters: Mapping[str, str] | None) -> dict[str, Any]:
    """The request a query's selector parameters stand for (``?op=clear;kind=blackout``)."""
    params = dict(parameters or {})
    if len(params) > MAX_PARAMETERS:
        raise FaultError(f"at most {MAX_PARAMETERS} selector parameters, got {len(params)}")
    for name, value in params.items():
        if len(name) > MAX_PARAMETER_CHARS or len(value) > MAX_PARAMETER_CHARS:
            raise FaultError(f"a selector parameter is at most {MAX_PARAMETER_CHARS} "
                             "characters")
    body: dict[str, Any] = dict(params)
    if "id" in body:
        text = body["id"].strip()
        if not (text.isdigit() and len(text) <= 12):
            raise FaultError(f"a fault id is an integer >= 1, got {body['id']!r}")
        body["id"] = int(text)
    body.setdefault("op", "list")
    if body["op"] in ("inject", "schedule"):
        raise FaultError(f"{body['op']} needs the faults as a JSON payload")
    return body


def parse_request(payload: bytes, parameters: Mapping[str, str] | None = None) -> FaultRequest:
    """The request in a query's payload (or its selector parameters); ``FaultError`` with
    the reason, one line, if it is too big, too deep, malformed or out of range."""
    if payload and payload.strip():
        try:
            body: Any = loads_bounded(payload, max_bytes=MAX_REQUEST_BYTES,
                                      max_depth=MAX_REQUEST_DEPTH)
        except PayloadError as exc:
            raise FaultError(str(exc)) from None
    else:
        body = _parameters_body(parameters)
    if isinstance(body, list):
        return FaultRequest("inject", tuple((f, None) for f in _fault_list(body, "faults")))
    if not isinstance(body, Mapping):
        raise FaultError(f"the request must be a JSON object or list, got {type(body).__name__}")
    if "op" not in body and "kind" in body:
        return FaultRequest("inject", ((fault_from_dict(body), None),))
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
    active: list[dict[str, Any]] = []
    pending: list[dict[str, Any]] = []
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


class LocalFaultClient(FaultRequester):
    """Fault requests applied at once to the channels of a SITL in this process (lockstep):
    the same methods and replies as ``link_models.zenoh_session.FaultClient``, with no zenoh
    between. ``now()`` is the SITL's simulated time."""

    def __init__(self, channels: Mapping[str, BandChannel], now: Callable[[], float],
                 sysid: int) -> None:
        self.channels = channels
        self.now = now
        self.sysid = sysid

    def request(self, band: str, body: Any = None) -> dict[str, Any]:
        now = self.now()
        channel = self.channels.get(band)
        if channel is None:
            raise FaultRefusedError(f"unknown band {band!r} (bands: {', '.join(self.channels)})",
                                    {"ok": False, "band": band})
        try:
            req = parse_request(b"" if body is None else json.dumps(body).encode())
            reply = apply_request(channel, req, now)
        except (FaultError, TypeError, ValueError) as exc:
            raise FaultRefusedError(str(exc), {"ok": False, "sysid": self.sysid, "band": band,
                                               **fault_report(channel, now)}) from None
        return {"sysid": self.sysid, "band": band, **reply}
