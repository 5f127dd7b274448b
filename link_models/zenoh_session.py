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

import json
import time
from collections.abc import Sequence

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
