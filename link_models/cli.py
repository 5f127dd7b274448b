"""``amphib-link``: the link-model tools.

    amphib-link budget --band 2g4|40m [--water fresh|brackish|sea|oil] [--depth M | --height M]
                       [--distance M] [--ground-height M] [--direction down|up|both]
                       [--frame-bytes N] [--temperature C] [--conductivity S/M]
                       [--surface water|ground] [--json]

``budget`` prints the link budget line by line (powers, losses per segment, noise, margin,
PER).

    amphib-link relay --band 2g4|40m --vehicle udpin:HOST:PORT --ground udpout:HOST:PORT
                      [--water W] [--seed N] [--ground-antenna N,E,HEIGHT] [--home LAT,LON]
                      [--radio-status]

``relay`` forwards UDP MAVLink between a vehicle and a ground station through the band's link
model, the geometry from the vehicle's GLOBAL_POSITION_INT (``link_models.relay``,
``link_models.relay_udp``), until interrupted.

    amphib-link fault [--instance I] [--zenoh-connect EP] [--sysid N] --band 2g4|40m KIND
                      [--duration S] [--direction up|down|both] [--after S] [magnitudes] [--json]
    amphib-link fault ... --band B clear [--kind K] [--direction D] [--id N]
    amphib-link status [--instance I] [--zenoh-connect EP] [--sysid N] [--json]

``fault`` and ``status`` find the SITL on the zenoh simulation plane (docs/design.md): they
connect to instance I's endpoint (tcp/127.0.0.1:(7450 + I)), or to a router with
``--zenoh-connect``; a SITL (or router) that wants a login gets ``--zenoh-user`` and
``--zenoh-password-file``, and ``--zenoh-config`` adds a zenoh configuration (TLS).

Every command takes ``--version`` and ``-v``/``-q`` (the ``logging`` level), and exits as all
the project's command lines do (``protocols.console``): 0 done, 1 when the operation failed (a
SITL that is not there, or refuses), 2 for a usage mistake or bad input; an error is one line
on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any, NoReturn

from protocols.console import (
    EXIT_FAILED,
    EXIT_OK,
    EXIT_USAGE,
    add_standard_options,
    configure_logging,
)

if TYPE_CHECKING:
    import zenoh

    from link_models.bands import Band
    from link_models.budget import Direction, GroundAntenna, LinkGeometry
    from link_models.rf import Dielectric
    from link_models.zenoh_session import PlaneAuth

EXIT_PLANE = EXIT_FAILED  # no SITL answered, or it refused the request


class UsageError(Exception):
    """A mistake on the command line: one line for stderr."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message}")


def _finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return v


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="amphib-link", description="Link-model tools for the aero-amphibious "
                     "vehicle's radios (2.4 GHz and 40 MHz).")
    add_standard_options(parser)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    b = sub.add_parser("budget", help="compute a link budget, line by line",
                       description="Link budget between the default ground antenna and the "
                       "vehicle's antenna at a horizontal distance, in air (--height) or under "
                       "water (--depth).")
    b.add_argument("--band", required=True, help="2g4 or 40m")
    b.add_argument("--water", default="fresh",
                   help="fresh, brackish, sea or oil (default fresh)")
    where = b.add_mutually_exclusive_group()
    where.add_argument("--depth", type=_finite, metavar="M",
                       help="vehicle antenna depth below the surface (m)")
    where.add_argument("--height", type=_finite, metavar="M",
                       help="vehicle antenna height above the surface (m); default 0.05 "
                       "(floating) when no depth is given")
    b.add_argument("--distance", type=_finite, default=10.0, metavar="M",
                   help="horizontal distance from the ground antenna (m, default 10)")
    b.add_argument("--ground-height", type=_finite, default=None, metavar="M",
                   help="ground antenna height above the water surface (m, default 2)")
    b.add_argument("--direction", default="both", choices=("down", "up", "both"),
                   help="down = vehicle to ground, up = ground to vehicle (default both)")
    b.add_argument("--frame-bytes", type=int, default=None, metavar="N",
                   help="MAVLink frame length (default the band's reference frame, 40)")
    b.add_argument("--temperature", type=_finite, default=None, metavar="C",
                   help="water temperature (°C), overriding the preset's")
    b.add_argument("--conductivity", type=_finite, default=None, metavar="S/M",
                   help="conductivity (S/m), overriding the preset's")
    b.add_argument("--surface", default="water", choices=("water", "ground"),
                   help="what the air path runs over (default water)")
    b.add_argument("--json", action="store_true", help="print JSON instead of text")
    b.set_defaults(handler=_cmd_budget)
    _add_relay_parser(sub)
    _add_plane_parsers(sub)
    for p in sub.choices.values():
        _verbosity_options(p)
    return parser


def _verbosity_options(p: argparse.ArgumentParser) -> None:
    """-v/-q after the command too; SUPPRESS leaves the main parser's count when not given."""
    p.add_argument("-v", "--verbose", action="count", default=argparse.SUPPRESS,
                   help="more log output (-v info, -vv debug)")
    p.add_argument("-q", "--quiet", action="count", default=argparse.SUPPRESS,
                   help="errors only")


def _budget_inputs(args: argparse.Namespace
                   ) -> tuple[Band, Dielectric, LinkGeometry, GroundAntenna, Dielectric]:
    from link_models.bands import UnknownBandError, band
    from link_models.budget import GroundAntenna, LinkGeometry
    from link_models.media import UnknownMediumError, medium

    try:
        b = band(args.band)
    except UnknownBandError as exc:
        raise UsageError(f"amphib-link budget: --band: {exc}") from None
    try:
        m = medium(args.water)
    except UnknownMediumError as exc:
        raise UsageError(f"amphib-link budget: --water: {exc}") from None
    try:
        if args.temperature is not None:
            m = replace(m, temperature_c=args.temperature)
        if args.conductivity is not None:
            m = replace(m, conductivity_s_per_m=args.conductivity)
    except ValueError as exc:
        raise UsageError(f"amphib-link budget: {exc}") from None
    if args.distance < 0.0:
        raise UsageError("amphib-link budget: --distance must be >= 0 m")
    if args.depth is not None and args.depth < 0.0:
        raise UsageError("amphib-link budget: --depth must be >= 0 m (use --height above "
                         "water)")
    if args.height is not None and args.height < 0.0:
        raise UsageError("amphib-link budget: --height must be >= 0 m (use --depth under "
                         "water)")
    if args.frame_bytes is not None and not 1 <= args.frame_bytes <= 65535:
        raise UsageError("amphib-link budget: --frame-bytes must be within 1..65535")
    try:
        ground = GroundAntenna() if args.ground_height is None else \
            GroundAntenna(height_m=args.ground_height)
    except ValueError as exc:
        raise UsageError(f"amphib-link budget: --ground-height: {exc}") from None
    if args.depth is not None:
        geometry = LinkGeometry.at(args.distance, depth_m=args.depth, ground=ground) \
            if args.depth > 0.0 else LinkGeometry(
                (ground.north_m + args.distance, ground.east_m, 0.0), submerged=True)
    else:
        height = 0.05 if args.height is None else args.height
        geometry = LinkGeometry.at(args.distance, height_m=height, ground=ground)
    if geometry.antenna_ned_m[:2] == (ground.north_m, ground.east_m) and \
            geometry.height_m == ground.height_m:
        raise UsageError("amphib-link budget: the vehicle antenna is at the ground antenna")
    surface = medium("ground") if args.surface == "ground" else m
    return b, m, geometry, ground, surface


def _cmd_budget(args: argparse.Namespace) -> int:
    from link_models.budget import link_budget

    b, m, geometry, ground, surface = _budget_inputs(args)
    dirs: tuple[Direction, ...] = ("down", "up") if args.direction == "both" else (
        args.direction,)
    budgets = [link_budget(b, geometry, m, d, ground, frame_bytes=args.frame_bytes,
                           surface=surface) for d in dirs]
    if args.json:
        print(json.dumps({"band": b.name, "water": m.name,
                          "conductivity_s_per_m": m.conductivity_s_per_m,
                          "temperature_c": m.temperature_c,
                          "ground_height_m": ground.height_m,
                          "budgets": [x.as_dict() for x in budgets]}, indent=2))
        return 0
    where = (f"{geometry.depth_m:g} m deep" if geometry.in_water
             else f"{geometry.height_m:g} m above the surface")
    print(f"{b.name} link budget: {b.frequency_hz / 1e6:g} MHz, {b.modulation} at "
          f"{b.bit_rate_bps:g} b/s; {m.name} water (σ {m.conductivity_s_per_m:g} S/m, "
          f"{m.temperature_c:g} °C); vehicle antenna {where}, {budgets[0].path.horizontal_m:g} m "
          f"from the ground antenna ({ground.height_m:g} m high)")
    for x in budgets:
        label = "downlink (vehicle to ground)" if x.direction == "down" else \
            "uplink (ground to vehicle)"
        print(f"\n{label}, {x.frame_bytes}-byte frame:")
        for name, value, unit in x.lines():
            print(f"  {name:<38} {_fmt(value, unit)}")
    return 0


def _add_relay_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    r = sub.add_parser("relay", help="relay UDP MAVLink through a band's link model",
                       description="A UDP relay between any MAVLink vehicle and ground station "
                       "that applies a band's link model, with the geometry from the vehicle's "
                       "own GLOBAL_POSITION_INT (docs/link_models.md, 'Relay').")
    r.add_argument("--band", required=True, help="2g4 or 40m")
    r.add_argument("--vehicle", required=True, metavar="CONN",
                   help="vehicle side: udpin:HOST:PORT (listen where the vehicle sends; reply to "
                   "its source) or udpout:HOST:PORT (send to a listening vehicle)")
    r.add_argument("--ground", required=True, metavar="CONN",
                   help="ground side: udpout:HOST:PORT (send to the GCS's port; accept its "
                   "replies) or udpin:HOST:PORT (listen for a GCS)")
    r.add_argument("--water", default="fresh", help="fresh, brackish, sea or oil (default fresh)")
    r.add_argument("--seed", type=int, default=0, help="random seed of the channel (default 0)")
    r.add_argument("--ground-antenna", metavar="N,E,HEIGHT",
                   help="ground antenna: metres north and east of home, height above the water "
                   "(default 0,0,2)")
    r.add_argument("--home", metavar="LAT,LON",
                   help="home (degrees); default the vehicle's first GLOBAL_POSITION_INT")
    r.add_argument("--radio-status", action="store_true",
                   help="inject RADIO_STATUS each second on both sides, as SiK radios do")
    r.set_defaults(handler=_cmd_relay)


def _cmd_relay(args: argparse.Namespace) -> int:
    from link_models.relay_udp import EndpointError, open_relay, serve

    try:
        relay = open_relay(band=args.band, vehicle=args.vehicle, ground=args.ground,
                           water=args.water, seed=args.seed, ground_antenna=args.ground_antenna,
                           home=args.home, radio_status=args.radio_status)
    except EndpointError as exc:
        raise UsageError(f"amphib-link relay: {exc}") from None
    return serve(relay)


# -- fault and status: the simulation plane ----------------------------------------------------
_MAGNITUDE_OPTIONS = (  # option, Fault field, type, help
    ("--extra-loss-db", "extra_loss_db", "DB", "degrade: dB taken off the budget"),
    ("--loss-probability", "loss_probability", "P", "degrade: extra independent loss, 0..1"),
    ("--extra-latency", "extra_latency_s", "S", "degrade: added latency (s)"),
    ("--burst-p", "burst_p", "P", "degrade: Gilbert-Elliott good->bad probability"),
    ("--burst-r", "burst_r", "P", "degrade: Gilbert-Elliott bad->good probability"),
    ("--probability", "probability", "P", "corrupt, duplicate, reorder: share of frames"),
    ("--bit-flips", "bit_flips", "N", "corrupt: bits flipped per frame (1..64)"),
    ("--delay", "delay_s", "S", "duplicate: gap between copies; reorder: hold-back (s)"),
    ("--bit-rate", "bit_rate_bps", "BPS", "bandwidth: the air rate while it lasts (b/s)"),
)
FAULT_KIND_CHOICES = ("blackout", "degrade", "corrupt", "duplicate", "reorder", "bandwidth",
                      "clear")


def _add_plane_options(p: argparse.ArgumentParser, sysid_help: str) -> None:
    p.add_argument("--instance", type=int, default=0, metavar="I",
                   help="the SITL instance: connect to tcp/127.0.0.1:(7450 + I) (default 0)")
    p.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT",
                   help="connect here instead (a zenoh router or a SITL's --zenoh-listen); "
                   "repeatable")
    p.add_argument("--sysid", type=int, default=None, metavar="N", help=sysid_help)
    p.add_argument("--timeout", type=_finite, default=3.0, metavar="S",
                   help="wall-clock seconds to wait for the SITL (default 3)")
    p.add_argument("--zenoh-user", default=None, metavar="USER",
                   help="log in as USER (a SITL started with --zenoh-users, or a router that "
                   "asks), with --zenoh-password-file")
    p.add_argument("--zenoh-password-file", default=None, metavar="FILE",
                   help="the password of --zenoh-user: the file's first line")
    p.add_argument("--zenoh-config", default=None, metavar="FILE",
                   help="a zenoh JSON5 configuration to start from (TLS certificates)")
    p.add_argument("--json", action="store_true", help="print the SITL's JSON reply")


def _add_plane_parsers(sub: argparse._SubParsersAction[_Parser]) -> None:
    f = sub.add_parser("fault", help="inject or clear a link fault in a running SITL",
                       description="Inject a fault on one band of a running SITL (through its "
                       "zenoh fault queryable), or clear faults (KIND clear). Durations are "
                       "simulated seconds; the SITL's reply says what is active now.")
    _add_plane_options(f, "the vehicle's MAVLink system id (default 1 + instance)")
    f.add_argument("--band", required=True, choices=("2g4", "40m"), help="2g4 or 40m")
    f.add_argument("kind", metavar="KIND", choices=FAULT_KIND_CHOICES,
                   help=", ".join(FAULT_KIND_CHOICES))
    f.add_argument("--duration", type=_finite, default=None, metavar="S",
                   help="how long, simulated seconds (default until cleared)")
    f.add_argument("--after", type=_finite, default=None, metavar="S",
                   help="start S simulated seconds from now (default at once)")
    f.add_argument("--direction", default=None, choices=("up", "down", "both"),
                   help="down = vehicle to ground, up = ground to vehicle (default both; "
                   "for clear: every direction)")
    for option, field, metavar, help_ in _MAGNITUDE_OPTIONS:
        f.add_argument(option, dest=field, type=_finite, default=None, metavar=metavar,
                       help=help_)
    f.add_argument("--kind", dest="clear_kind", default=None,
                   choices=FAULT_KIND_CHOICES[:-1], help="clear: only faults of this kind")
    f.add_argument("--id", dest="clear_id", type=int, default=None, metavar="N",
                   help="clear: only the fault with this id")
    f.set_defaults(handler=_cmd_fault)
    s = sub.add_parser("status", help="live link state and active faults of a running SITL",
                       description="Live link state per band and direction (RSSI, SNR, PER, "
                       "counters, up/down) and the active faults, from a running SITL.")
    _add_plane_options(s, "the vehicle's MAVLink system id (default every SITL that answers)")
    s.set_defaults(handler=_cmd_status)


def _plane_endpoints(args: argparse.Namespace, command: str) -> list[str]:
    from link_models.zenoh_session import instance_endpoint

    if not 0 <= args.instance <= 99:
        raise UsageError(f"amphib-link {command}: --instance must be within 0..99")
    if args.sysid is not None and not 1 <= args.sysid <= 254:
        raise UsageError(f"amphib-link {command}: --sysid must be within 1..254")
    if not args.timeout > 0.0:
        raise UsageError(f"amphib-link {command}: --timeout must be > 0 s")
    for ep in args.zenoh_connect:
        proto, sep, where = ep.partition("/")
        if not (sep and proto and where):
            raise UsageError(f"amphib-link {command}: --zenoh-connect {ep!r}: expected a "
                             "zenoh endpoint such as tcp/127.0.0.1:7447")
    return list(args.zenoh_connect) or [instance_endpoint(args.instance)]


class _PlaneError(Exception):
    """No SITL, or a refusal: one line for stderr, exit 1."""


def _plane_auth(args: argparse.Namespace, command: str) -> PlaneAuth | None:
    from link_models.zenoh_session import PlaneAuth, PlaneConfigError

    try:
        return PlaneAuth.from_options(args.zenoh_user, args.zenoh_password_file,
                                      config_file=args.zenoh_config)
    except PlaneConfigError as exc:
        raise UsageError(f"amphib-link {command}: {exc}") from None


def _open_plane(args: argparse.Namespace, command: str) -> zenoh.Session:
    import zenoh

    from link_models.zenoh_session import PlaneConfigError, open_session, wait_for_peer

    endpoints = _plane_endpoints(args, command)
    auth = _plane_auth(args, command)
    try:
        session = open_session(connect=endpoints, auth=auth)
    except PlaneConfigError as exc:
        raise UsageError(f"amphib-link {command}: {exc}") from None
    except zenoh.ZError as exc:
        raise UsageError(f"amphib-link {command}: cannot open a zenoh session to "
                         f"{', '.join(endpoints)}: {str(exc).split(' at /')[0]}") from None
    if not wait_for_peer(session, min(args.timeout, 2.0)):
        session.close()  # type: ignore[no-untyped-call]  # zenoh's stub leaves it bare
        hint = ("" if args.zenoh_connect else
                f" (is amphib-sitl --instance {args.instance} running?)")
        if auth is None or auth.user is None:
            hint += " (a SITL started with --zenoh-users wants --zenoh-user and " \
                    "--zenoh-password-file)"
        else:
            hint += f" (or it refused the login of {auth.user})"
        raise _PlaneError(f"amphib-link {command}: no SITL answered at "
                            f"{', '.join(endpoints)}{hint}")
    return session


def _fault_body(args: argparse.Namespace) -> dict[str, Any]:
    from link_models.bands import band
    from link_models.faults import MAX_LEAD_S, FaultError, fault_from_dict

    if args.kind == "clear":
        given = [o for o, field, _m, _h in _MAGNITUDE_OPTIONS if getattr(args, field) is not None]
        if args.duration is not None or args.after is not None:
            given += ["--duration" if args.duration is not None else "--after"]
        if given:
            raise UsageError(f"amphib-link fault: clear takes --kind, --direction or --id, "
                             f"not {given[0]}")
        if args.clear_id is not None and (args.clear_kind or args.direction):
            raise UsageError("amphib-link fault: clear by --id, or by --kind/--direction, "
                             "not both")
        body: dict[str, Any] = {"op": "clear"}
        if args.clear_kind is not None:
            body["kind"] = args.clear_kind
        if args.direction is not None:
            body["direction"] = args.direction
        if args.clear_id is not None:
            body["id"] = args.clear_id
        return body
    if args.clear_kind is not None or args.clear_id is not None:
        raise UsageError("amphib-link fault: --kind and --id go with KIND clear")
    fields: dict[str, Any] = {"kind": args.kind, "direction": args.direction or "both"}
    if args.duration is not None:
        fields["duration_s"] = args.duration
    for _o, field, _m, _h in _MAGNITUDE_OPTIONS:
        value = getattr(args, field)
        if value is not None:
            fields[field] = int(value) if field == "bit_flips" and value.is_integer() else value
    if args.after is not None and not 0.0 <= args.after <= MAX_LEAD_S:
        raise UsageError(f"amphib-link fault: --after must be within 0..{MAX_LEAD_S:g} s")
    try:
        fault = fault_from_dict(fields)  # the SITL checks again; say what is wrong first
        fault.check_band(band(args.band))
    except FaultError as exc:
        raise UsageError(f"amphib-link fault: {exc}") from None
    if args.after is not None:
        return {"op": "schedule", "schedule": [{"after_s": args.after,
                                                "fault": fault.to_dict()}]}
    return {"op": "inject", "fault": fault.to_dict()}


def _describe_fault(f: dict[str, Any]) -> str:
    extra = {k: v for k, v in f.items()
             if k not in ("id", "kind", "direction", "start_s", "duration_s", "end_s")}
    until = "until cleared" if f.get("end_s") is None else f"until {f['end_s']:.2f} s"
    mags = "".join(f", {k} {v:g}" for k, v in extra.items())
    return f"#{f['id']} {f['kind']} ({f['direction']}{mags}) from {f['start_s']:.2f} s {until}"


def _faults_lines(reply: dict[str, Any], indent: str = "  ") -> list[str]:
    lines = [f"{indent}active: {_describe_fault(f)}" for f in reply.get("active", [])]
    lines += [f"{indent}pending: {_describe_fault(f)}" for f in reply.get("pending", [])]
    return lines or [f"{indent}no faults"]


def _cmd_fault(args: argparse.Namespace) -> int:
    from link_models.zenoh_session import FaultClient, FaultRefusedError, NoSitlError

    body = _fault_body(args)
    sysid = 1 + args.instance if args.sysid is None else args.sysid
    session = _open_plane(args, "fault")
    try:
        reply = FaultClient(session, sysid, timeout_s=args.timeout).request(args.band, body)
    except NoSitlError as exc:
        raise _PlaneError(f"amphib-link fault: {exc}") from None
    except FaultRefusedError as exc:
        raise _PlaneError(f"amphib-link fault: refused by sysid {sysid}: {exc.reason}") \
            from None
    finally:
        session.close()  # type: ignore[no-untyped-call]  # zenoh's stub leaves it bare
    if args.json:
        print(json.dumps(reply, indent=2))
        return 0
    try:
        done = (f"added {', '.join(f'#{i}' for i in reply['added'])}"
                if reply["op"] != "clear" else f"cleared {reply['removed']}")
        lines = [f"sysid {sysid} {args.band} at {reply['time_s']:.2f} s: {done}",
                 *_faults_lines(reply)]
    except (KeyError, TypeError, ValueError) as exc:
        raise _PlaneError(f"amphib-link fault: sysid {sysid} sent a malformed reply "
                          f"({type(exc).__name__}: {exc})") from None
    print("\n".join(lines))
    return 0


def _state_line(name: str, d: dict[str, Any]) -> str:
    c = d["counters"]
    return (f"  {name:<4} {'up' if d['up'] else 'DOWN':<4}  RSSI {d['rssi_dbm']:7.1f} dBm  "
            f"SNR {d['snr_db']:6.1f} dB  PER {d['per']:.3f}  delivered {c['delivered']}/"
            f"{c['offered']}  lost {c['lost']}  queue-dropped {c['dropped_queue']}  "
            f"queue {d['queue_bytes']} B")


def _cmd_status(args: argparse.Namespace) -> int:
    from link_models.zenoh_session import FaultClient

    sysid = args.sysid
    session = _open_plane(args, "status")
    try:
        client = FaultClient(session, sysid or 0, timeout_s=args.timeout)
        key = f"amphib/{'*' if sysid is None else sysid}/link/*/fault"
        replies = [r for r in client.query(key, {"op": "list"}) if r.get("ok") is not False]
    finally:
        session.close()  # type: ignore[no-untyped-call]  # zenoh's stub leaves it bare
    if not replies:
        who = "no SITL" if sysid is None else f"no SITL with sysid {sysid}"
        raise _PlaneError(f"amphib-link status: {who} answered on {key}")
    replies.sort(key=lambda r: (str(r.get("sysid", "")).zfill(3), str(r.get("band", ""))))
    if args.json:
        print(json.dumps(replies, indent=2))
        return 0
    try:
        lines = [line for r in replies for line in _status_lines(r)]
    except (KeyError, TypeError, ValueError) as exc:
        raise _PlaneError(f"amphib-link status: a malformed reply ({type(exc).__name__}: "
                          f"{exc})") from None
    print("\n".join(lines))
    return 0


def _status_lines(r: dict[str, Any]) -> list[str]:
    link = r["link"]
    g = link["geometry"]
    where = f"{g['depth_m']:.2f} m deep" if g["in_water"] else "in air"
    return [f"sysid {r['sysid']} {r['band']} at {r['time_s']:.2f} s (antenna {where}):",
            _state_line("down", link["down"]), _state_line("up", link["up"]),
            *_faults_lines(r)]


def _fmt(value: float, unit: str) -> str:
    if unit == "":
        return f"{value:.3g}"
    if unit == "bits":
        return f"{value:.0f} bits"
    if math.isinf(value):
        return f"{'-' if value < 0 else ''}inf {unit}"
    return f"{value:8.2f} {unit}"


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(args_list)
        configure_logging(args)
        if getattr(args, "handler", None) is None:
            raise UsageError("amphib-link: no command given: budget, relay, fault or status "
                             "(amphib-link --help says more)")
        status: int = args.handler(args)
        return status
    except UsageError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_USAGE
    except _PlaneError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_PLANE
    except KeyboardInterrupt:
        print("amphib-link: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `amphib-link budget ... | head`
        return EXIT_OK
