"""Zenoh sessions for the simulation plane, loopback-only unless told otherwise (docs/design.md).

zenoh's defaults listen on every interface and scout by multicast, and a session open waits
for scouting (``scouting/delay``). Every session in this project instead:

- listens only where it is told (``listen``; none at all when ``listen`` is empty or ``None``),
- connects only where it is told (``connect``: a SITL instance's endpoint or a router),
- has multicast scouting off and ``scouting/delay`` 0 (opens in milliseconds),
- has gossip on, so a star of peers around one SITL still discovers each other.

SITL instance ``I`` listens on :func:`instance_endpoint` ``(I)`` = ``tcp/127.0.0.1:(7450 + I)``;
tools that address instance ``I`` connect there. A session opened with ``mode="router"`` is a
zenoh router: no separate binary is needed.

Off loopback the plane is authenticated (``PlaneAuth``): zenoh's user/password — a session
that accepts connections checks them against a dictionary file (``users_file``, lines
``user:password``), a session that connects sends its own (``user``, ``password``) — and a
session that accepts with a dictionary applies :func:`plane_access_control`: every user may
read the plane, only the operators may use the fault queryables. A zenoh configuration file
(``config_file``: TLS, or access control of one's own) is read first; where to listen and
connect, and scouting, always come from here. :func:`credential_problems` says what is missing
for endpoints off loopback. Every session also caps a zenoh message at
``MAX_MESSAGE_BYTES`` (zenoh's default reassembles up to 1 GiB from anyone).
"""

from __future__ import annotations

import abc
import builtins  # FaultRequester.list shadows list in its class body
import ipaddress
import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

from link_models.plane_json import PayloadError, loads_bounded

ZENOH_BASE_PORT = 7450
"""SITL instance ``I`` listens on ``tcp/127.0.0.1:(ZENOH_BASE_PORT + I)``."""

_MODES = ("peer", "client", "router")
MAX_MESSAGE_BYTES = 1 << 20
"""The largest zenoh message a session takes; every payload of the plane is far smaller."""
MAX_REPLY_BYTES = 1 << 20
MAX_REPLY_DEPTH = 8  # a list reply: reply / link / down / faults / [fault]


def instance_endpoint(instance: int) -> str:
    """The zenoh endpoint SITL instance ``instance`` listens on."""
    if instance < 0:
        raise ValueError(f"instance must be >= 0, got {instance}")
    return f"tcp/127.0.0.1:{ZENOH_BASE_PORT + instance}"


class PlaneConfigError(ValueError):
    """Credentials or a zenoh configuration that cannot be used; the message is one line."""


def _read_line(path: Path, what: str) -> str:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else "not UTF-8"
        raise PlaneConfigError(f"{what} {path}: cannot read it ({reason})") from None
    lines = text.splitlines()
    if not lines or not lines[0]:
        raise PlaneConfigError(f"{what} {path}: the first line is empty")
    return lines[0]


def _check_user(user: str, what: str) -> str:
    if not user or ":" in user or any(c.isspace() for c in user) or len(user) > 64:
        raise PlaneConfigError(f"{what} {user!r}: a user name is 1-64 characters, no ':' or "
                               "spaces")
    return user


def read_users(path: Path) -> tuple[str, ...]:
    """The user names of a zenoh user/password dictionary (``user:password`` a line; blank
    lines ignored); ``PlaneConfigError`` if it is unreadable, malformed or empty."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else "not UTF-8"
        raise PlaneConfigError(f"--zenoh-users {path}: cannot read it ({reason})") from None
    users = []
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        user, sep, password = line.partition(":")
        if not (sep and user and password) or ":" in user or user != user.strip():
            raise PlaneConfigError(f"--zenoh-users {path}: line {n} is not user:password")
        users.append(user)
    if not users:
        raise PlaneConfigError(f"--zenoh-users {path}: no user:password line")
    return tuple(users)


@dataclass(frozen=True)
class PlaneAuth:
    """How one session of the plane authenticates (see the module docstring). Build it with
    ``from_options`` (files read and checked, one-line ``PlaneConfigError`` otherwise)."""

    user: str | None = None  # our login where we connect
    password: str | None = None
    users_file: Path | None = None  # whom we accept: zenoh's user/password dictionary
    operators: tuple[str, ...] = ()  # who may use the fault queryables (empty: every user)
    config_file: Path | None = None  # a zenoh JSON5 configuration read first (TLS, ...)

    @classmethod
    def from_options(cls, user: str | None = None, password_file: str | Path | None = None,
                     users_file: str | Path | None = None, operators: Sequence[str] = (),
                     config_file: str | Path | None = None) -> PlaneAuth | None:
        """The ``--zenoh-*`` options as a ``PlaneAuth`` (None when none is given)."""
        if not (user or password_file or users_file or operators or config_file):
            return None
        if (user is None) != (password_file is None):
            raise PlaneConfigError("--zenoh-user and --zenoh-password-file go together")
        password = None
        if user is not None and password_file is not None:
            _check_user(user, "--zenoh-user")
            password = _read_line(Path(password_file), "--zenoh-password-file")
        users = None
        if users_file is not None:
            users = read_users(Path(users_file))
        for op in operators:
            _check_user(op, "--zenoh-operator")
            if users is not None and op not in users:
                raise PlaneConfigError(f"--zenoh-operator {op}: not a user of --zenoh-users "
                                       f"{users_file}")
        if operators and users_file is None and config_file is None:
            raise PlaneConfigError("--zenoh-operator needs --zenoh-users (whom to accept)")
        if config_file is not None and not Path(config_file).is_file():
            raise PlaneConfigError(f"--zenoh-config {config_file}: no such file")
        return cls(user=user, password=password,
                   users_file=None if users_file is None else Path(users_file).resolve(),
                   operators=tuple(operators),
                   config_file=None if config_file is None else Path(config_file).resolve())


def plane_access_control(operators: Sequence[str] = ()) -> dict[str, Any]:
    """zenoh ``access_control`` for a session that accepts users: deny by default; every
    connection (each one authenticated: the dictionary admits no one else) may subscribe to
    ``amphib/**`` (truth, link state, the ground station's state, liveliness) and publish
    ``amphib/gcs/**``; the fault queryables ``amphib/*/link/*/fault`` answer only
    ``operators`` (everyone when there are none). No client may declare a queryable or
    publish on a SITL's keys, so none can pose as a SITL."""
    faults = "amphib/*/link/*/fault"
    rules = [
        {"id": "plane-out", "permission": "allow", "flows": ["egress"],
         "messages": ["put", "delete", "liveliness_token"], "key_exprs": ["amphib/**"]},
        {"id": "plane-subscribe", "permission": "allow", "flows": ["ingress", "egress"],
         "messages": ["declare_subscriber", "declare_liveliness_subscriber",
                      "liveliness_query"], "key_exprs": ["amphib/**"]},
        {"id": "gcs-state", "permission": "allow", "flows": ["ingress"],
         "messages": ["put", "delete"], "key_exprs": ["amphib/gcs/**"]},
        {"id": "faults-in", "permission": "allow", "flows": ["ingress"],
         "messages": ["query"], "key_exprs": [faults]},
        {"id": "faults-out", "permission": "allow", "flows": ["egress"],
         "messages": ["reply", "declare_queryable"], "key_exprs": [faults]},
    ]
    everyone = ["plane-out", "plane-subscribe", "gcs-state"]
    # A subject with no attributes matches every connection. Under "deny" zenoh only weighs
    # allow rules, so the operators' extra rights are a second policy, not an exception.
    subjects: list[dict[str, Any]] = [{"id": "everyone"}]
    policies = [{"id": "plane", "rules": everyone if operators else
                 [*everyone, "faults-in", "faults-out"], "subjects": ["everyone"]}]
    if operators:
        subjects.append({"id": "operators", "usernames": list(operators)})
        policies.append({"id": "faults", "rules": ["faults-in", "faults-out"],
                         "subjects": ["operators"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def _get(config: zenoh.Config, key: str) -> Any:
    try:
        return json.loads(config.get_json(key))
    except Exception:  # an unset key, or one this zenoh does not know
        return None


def _insert(config: zenoh.Config, key: str, value: Any) -> None:
    try:
        config.insert_json5(key, json.dumps(value))
    except Exception as exc:  # zenoh.ZError: a value the configuration file made impossible
        reason = str(exc).split(" at /")[0]
        raise PlaneConfigError(f"zenoh configuration {key}: {reason}") from None


def _apply_auth(config: zenoh.Config, auth: PlaneAuth, accepts: bool) -> None:
    if auth.user is not None and auth.password is not None:
        _insert(config, "transport/auth/usrpwd/user", auth.user)
        _insert(config, "transport/auth/usrpwd/password", auth.password)
    if auth.users_file is not None:
        _insert(config, "transport/auth/usrpwd/dictionary_file", str(auth.users_file))
    own_acl = _get(config, "access_control/enabled") is True
    if accepts and not own_acl and _get(config, "transport/auth/usrpwd/dictionary_file"):
        _insert(config, "access_control", plane_access_control(auth.operators))


def _base_config(auth: PlaneAuth | None) -> zenoh.Config:
    if auth is None or auth.config_file is None:
        return zenoh.Config()
    try:
        return zenoh.Config.from_file(str(auth.config_file))
    except Exception as exc:  # zenoh.ZError: unreadable, not JSON5, an unknown key
        reason = " ".join(str(exc).split(" at /")[0].split())
        raise PlaneConfigError(f"--zenoh-config {auth.config_file}: {reason[:200]}") from None


def session_config(
    listen: Sequence[str] | None = None,
    connect: Sequence[str] | None = None,
    mode: str = "peer",
    auth: PlaneAuth | None = None,
) -> zenoh.Config:
    """A zenoh configuration with the loopback-only settings above.

    ``listen``: endpoints to listen on (``None`` or empty: listen nowhere). ``connect``:
    endpoints to connect to (a SITL instance or a router). ``mode``: "peer", "client" or
    "router". ``auth``: credentials, access control and a configuration file to start from
    (``PlaneConfigError`` if they cannot be used).
    """
    if mode not in _MODES:
        raise ValueError(f"mode must be one of {', '.join(_MODES)}, got {mode!r}")
    if mode == "client" and not connect:
        raise ValueError("a zenoh client needs at least one endpoint to connect to")
    config = _base_config(auth)
    _insert(config, "mode", mode)
    _insert(config, "listen/endpoints", list(listen or []))
    _insert(config, "connect/endpoints", list(connect or []))
    _insert(config, "scouting/multicast/enabled", False)
    _insert(config, "scouting/delay", 0)
    if mode != "client":
        _insert(config, "scouting/gossip/enabled", True)
    _insert(config, "transport/link/rx/max_message_size", MAX_MESSAGE_BYTES)
    if auth is not None:
        _apply_auth(config, auth, accepts=bool(listen))
    return config


def is_loopback_endpoint(endpoint: str) -> bool:
    """Whether a zenoh endpoint (``tcp/127.0.0.1:7450``, ``tls/[::1]:7450``,
    ``unixsock-stream/PATH``) stays on this machine: a loopback address or ``localhost``, or
    a Unix socket. ``0.0.0.0``, ``[::]``, any other address or name: no."""
    proto, _, rest = endpoint.partition("/")
    address = rest.split("#", 1)[0].split("?", 1)[0]
    if proto == "unixsock-stream":
        return bool(address)
    if proto not in ("tcp", "udp", "tls", "quic", "ws"):
        return False
    host = address.rsplit(":", 1)[0] if ":" in address else address
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def credential_problems(listen: Sequence[str], connect: Sequence[str],
                        config: zenoh.Config) -> list[str]:
    """What ``config`` lacks for the endpoints off loopback (one line each; none: fine).
    Listening there needs a user dictionary (or TLS with client certificates, ``enable_mtls``);
    connecting there needs a login (or a client certificate)."""
    problems = []
    accepts_users = bool(_get(config, "transport/auth/usrpwd/dictionary_file"))
    mtls = _get(config, "transport/link/tls/enable_mtls") is True
    login = bool(_get(config, "transport/auth/usrpwd/user")) and \
        bool(_get(config, "transport/auth/usrpwd/password"))
    client_cert = bool(_get(config, "transport/link/tls/connect_certificate"))
    for ep in listen:
        if not is_loopback_endpoint(ep) and not (accepts_users or mtls):
            problems.append(f"--zenoh-listen {ep} is not loopback: anyone who reaches it could "
                            "inject faults; give --zenoh-users FILE (or a --zenoh-config with "
                            "TLS client certificates)")
            break
    for ep in connect:
        if not is_loopback_endpoint(ep) and not (login or client_cert):
            problems.append(f"--zenoh-connect {ep} is not loopback: log in there with "
                            "--zenoh-user and --zenoh-password-file (or a --zenoh-config with "
                            "a client certificate)")
            break
    return problems


def open_session(
    listen: Sequence[str] | None = None,
    connect: Sequence[str] | None = None,
    mode: str = "peer",
    auth: PlaneAuth | None = None,
) -> zenoh.Session:
    """Open a zenoh session configured by :func:`session_config`.

    Raises ``zenoh.ZError`` when zenoh refuses (e.g. the listen port is taken),
    ``PlaneConfigError`` for credentials or a configuration file that cannot be used.
    """
    return zenoh.open(session_config(listen, connect, mode, auth))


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


# -- the keys (docs/design.md, Simulation plane) ---------------------------------------------------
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
    """A reply as (ok, body); a reply that is not a bounded JSON object (whoever answered:
    on an open plane anyone may) is an error body saying so."""
    ok = reply.ok
    answer = ok if ok is not None else reply.err
    if answer is None:
        raise RuntimeError("a zenoh reply with neither a sample nor an error")
    payload = answer.payload.to_bytes()
    try:
        body = loads_bounded(payload, max_bytes=MAX_REPLY_BYTES, max_depth=MAX_REPLY_DEPTH,
                             what="the reply")
    except PayloadError as exc:
        body = {"ok": False, "error": str(exc)}
    if not isinstance(body, dict):
        body = {"ok": False, "error": "the reply is not a JSON object"}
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
              ids: builtins.list[int] | None = None) -> dict[str, Any]:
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
            raise NoSitlError(f"no SITL with sysid {self.sysid} answered on {key} (not "
                              "running, another sysid, or this login may not use faults)")
        reply = replies[0]
        if reply.get("ok") is False:
            raise FaultRefusedError(str(reply.get("error", "refused")), reply)
        return reply


def _fault_dict(fault: Any) -> dict[str, Any]:
    to_dict = getattr(fault, "to_dict", None)
    return to_dict() if callable(to_dict) else dict(fault)
