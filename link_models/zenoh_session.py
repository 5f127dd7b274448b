"""Zenoh sessions for the simulation plane, loopback-only unless told otherwise (DESIGN.md §5).

zenoh's defaults listen on every interface and scout by multicast, and a session open waits
for scouting (``scouting/delay``). Every session in this project instead:

- listens only where it is told (``listen``; none at all when ``listen`` is empty or ``None``),
- connects only where it is told (``connect``: a SITL instance's endpoint or a router),
- has multicast scouting off and ``scouting/delay`` 0 (opens in milliseconds),
- has gossip on, so a star of peers around one SITL still discovers each other.

SITL instance ``I`` listens on :func:`instance_endpoint` ``(I)`` = ``tcp/127.0.0.1:(7450 + I)``;
tools that address instance ``I`` connect there. A session opened with ``mode="router"`` is a
zenoh router: no separate binary is needed.
"""

from __future__ import annotations

import abc
import json
import time
from collections.abc import Sequence
from typing import Any

import zenoh

ZENOH_BASE_PORT = 7450
"""SITL instance ``I`` listens on ``tcp/127.0.0.1:(ZENOH_BASE_PORT + I)``."""

_MODES = ("peer", "client", "router")


def instance_endpoint(instance: int) -> str:
    """The zenoh endpoint SITL instance ``instance`` listens on."""
    if instance < 0:
        raise ValueError(f"instance must be >= 0, got {instance}")
    return f"tcp/127.0.0.1:{ZENOH_BASE_PORT + instance}"


def session_config(
    listen: Sequence[str] | None = None,
    connect: Sequence[str] | None = None,
    mode: str = "peer",
) -> zenoh.Config:
    """A zenoh configuration with the loopback-only settings above.

    ``listen``: endpoints to listen on (``None`` or empty: listen nowhere). ``connect``:
    endpoints to connect to (a SITL instance or a router). ``mode``: "peer", "client" or
    "router".
    """
    if mode not in _MODES:
        raise ValueError(f"mode must be one of {', '.join(_MODES)}, got {mode!r}")
    if mode == "client" and not connect:
        raise ValueError("a zenoh client needs at least one endpoint to connect to")
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("listen/endpoints", json.dumps(list(listen or [])))
    config.insert_json5("connect/endpoints", json.dumps(list(connect or [])))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("scouting/delay", "0")
    if mode != "client":
        config.insert_json5("scouting/gossip/enabled", "true")
    return config


def open_session(
    listen: Sequence[str] | None = None,
    connect: Sequence[str] | None = None,
    mode: str = "peer",
) -> zenoh.Session:
    """Open a zenoh session configured by :func:`session_config`.

    Raises ``zenoh.ZError`` when zenoh refuses (e.g. the listen port is taken).
    """
    return zenoh.open(session_config(listen, connect, mode))


def wait_for_peer(session: zenoh.Session, timeout: float = 2.0) -> bool:
    """Wait until ``session`` is connected to at least one peer or router.

    A session opens before its ``connect`` endpoints are reached (opening does not fail when
    nothing listens there), so a tool that addresses a SITL waits here first; ``False`` means
    nothing answered within ``timeout`` seconds (wall clock).
    """
    deadline = time.monotonic() + timeout
    while True:
        info = session.info
        if any(True for _ in info.peers_zid()) or any(True for _ in info.routers_zid()):
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.005)


# -- the keys of DESIGN.md §5 --------------------------------------------------------------------
PLANE_BANDS = ("2g4", "40m")


def truth_key(sysid: int | str) -> str:
    """``amphib/<sysid>/truth``: the SITL's ground truth (JSON)."""
    return f"amphib/{sysid}/truth"


def link_state_key(sysid: int | str, band: str) -> str:
    """``amphib/<sysid>/link/<band>/state``: live link state per direction (JSON)."""
    return f"amphib/{sysid}/link/{band}/state"


def fault_key(sysid: int | str, band: str) -> str:
    """``amphib/<sysid>/link/<band>/fault``: the SITL's fault queryable."""
    return f"amphib/{sysid}/link/{band}/fault"


def alive_key(sysid: int | str) -> str:
    """``amphib/<sysid>/alive``: the SITL's liveliness token."""
    return f"amphib/{sysid}/alive"


def gcs_state_key(sysid: int | str) -> str:
    """``amphib/gcs/<sysid>/state``: the ground station's view of vehicle ``sysid``."""
    return f"amphib/gcs/{sysid}/state"


# -- a client of the fault queryable -------------------------------------------------------------
class PlaneError(RuntimeError):
    """Nothing answered on the simulation plane, or what answered refused."""


class NoSitlError(PlaneError):
    """No SITL answered the query (not running, wrong sysid, wrong endpoint)."""


class FaultRefusedError(PlaneError):
    """The SITL refused a fault request; ``reason`` says why, ``reply`` is its whole answer.
    Nothing was applied."""

    def __init__(self, reason: str, reply: dict[str, Any]) -> None:
        super().__init__(reason)
        self.reason = reason
        self.reply = reply


def _decode_reply(reply: zenoh.Reply) -> tuple[bool, dict[str, Any]]:
    ok = reply.ok
    payload = ok.payload if ok is not None else reply.err.payload
    text = payload.to_string()
    try:
        body = json.loads(text)
    except ValueError:
        body = {"ok": False, "error": text}
    if not isinstance(body, dict):
        body = {"ok": False, "error": text}
    return ok is not None and body.get("ok", True) is not False, body


class FaultRequester(abc.ABC):
    """The fault requests a SITL takes, as calls: each builds the request body and hands it to
    ``request(band, body)``, which returns the SITL's reply (a dict: ``active`` and ``pending``
    faults with their ids, ``time_s``, ...) or raises ``FaultRefusedError`` (the reason;
    nothing applied). ``FaultClient`` sends them over zenoh; ``LocalFaultClient``
    (``firmware_sim.sitl.fault_requests``) applies them in-process, in lockstep."""

    @abc.abstractmethod
    def request(self, band: str, body: Any = None) -> dict[str, Any]:
        """One request to one band; the reply, or ``FaultRefusedError``."""

    def inject(self, band: str, *faults: Any) -> dict[str, Any]:
        """Add faults (``Fault`` values or their dicts), all or none."""
        return self.request(band, {"op": "inject", "faults": [_fault_dict(f) for f in faults]})

    def schedule(self, band: str, entries: list[tuple[float, Any]]) -> dict[str, Any]:
        """A sequence: each ``(after_s, fault)`` starts ``after_s`` simulated seconds from now."""
        return self.request(band, {"op": "schedule", "schedule": [
            {"after_s": after, "fault": _fault_dict(f)} for after, f in entries]})

    def list(self, band: str) -> dict[str, Any]:
        """The faults now, and the live link state (``link``)."""
        return self.request(band, {"op": "list"})

    def clear(self, band: str, kind: str | None = None, direction: str | None = None,
              ids: list[int] | None = None) -> dict[str, Any]:
        """Remove faults: all, or of a kind / direction, or these ids."""
        body: dict[str, Any] = {"op": "clear"}
        if kind is not None:
            body["kind"] = kind
        if direction is not None:
            body["direction"] = direction
        if ids is not None:
            body["ids"] = list(ids)
        return self.request(band, body)


class FaultClient(FaultRequester):
    """Talks to SITL ``sysid``'s fault queryables (``amphib/<sysid>/link/<band>/fault``).

    Every method returns the SITL's JSON reply or raises ``FaultRefusedError`` (the reason;
    nothing applied) or ``NoSitlError``. ``timeout_s`` is wall-clock time to wait for the
    answer.
    """

    def __init__(self, session: zenoh.Session, sysid: int, timeout_s: float = 5.0) -> None:
        self.session = session
        self.sysid = sysid
        self.timeout_s = timeout_s

    def query(self, key: str, body: Any = None) -> list[dict[str, Any]]:
        """Every reply to a query on ``key`` (a pattern may reach several bands or SITLs);
        refusals come back as replies with ``ok`` False."""
        payload = None if body is None else json.dumps(body)
        for attempt in range(20):
            t0 = time.monotonic()
            replies = list(self.session.get(key, payload=payload, timeout=self.timeout_s))
            if replies or time.monotonic() - t0 > 0.5 * self.timeout_s:
                break
            # Nothing matched yet: just connected, the SITL's queryable may still be on its
            # way. Asking again cannot double-apply: no queryable saw the first query.
            if attempt < 19:
                time.sleep(0.05)
        return [_decode_reply(r)[1] for r in replies]

    def request(self, band: str, body: Any = None) -> dict[str, Any]:
        """One request to one band's queryable; its reply, or ``FaultRefusedError``."""
        key = fault_key(self.sysid, band)
        replies = self.query(key, body)
        if not replies:
            raise NoSitlError(f"no SITL with sysid {self.sysid} answered on {key}")
        reply = replies[0]
        if reply.get("ok") is False:
            raise FaultRefusedError(str(reply.get("error", "refused")), reply)
        return reply


def _fault_dict(fault: Any) -> dict[str, Any]:
    to_dict = getattr(fault, "to_dict", None)
    return to_dict() if callable(to_dict) else dict(fault)
