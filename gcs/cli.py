"""``amphib-gcs``: the ground station's command line (docs/gcs.md).

    amphib-gcs fly PLAN [--instance I] [--out DIR] [--resume] [--json]
    amphib-gcs fly PLAN --lockstep [--seed N] [--out DIR] [--param NAME=VALUE] [--gps TYPE]
    amphib-gcs upload FILE [--phase N]        .toml (one phase), WPL (.waypoints, .txt) or .plan
    amphib-gcs download FILE                  WPL (.waypoints, .txt, .mission) or .plan
    amphib-gcs params [NAME ...] [--json]     the vehicle's parameters
    amphib-gcs status [--json]
    amphib-gcs check PLAN [--json]            comms-aware prediction, no vehicle needed
    amphib-gcs plot TLOG [TLOG ...] -o out.png
    amphib-gcs campaign PLAN --trials N --out DIR [--seed S] [--vary KEY=SPEC]... [--resume]
    amphib-gcs campaign --replay DIR --trial I [--out TLOGDIR]   (gcs.campaign.command)

PLAN (and a .toml FILE) may name a ready plan ("smoke", "bridge_inspection"): a path that
exists is taken first (``missions.ready.resolve_plan``). Every command takes ``--version`` and
``-v``/``-q`` (``protocols.console``); transfers draw a progress bar on stderr when it is a
terminal. ``fly --json`` writes one JSON object a line as the flight goes (each event), the
summary last.

Vehicle commands connect to instance I's ground ports (``--instance``, default 0; ``--links``
picks which) or to explicit ``--connect LINK=URL`` connection strings (``udpin:HOST:PORT``,
``udpout:HOST:PORT``, ``tcp:HOST:PORT``); ``--signing-key HEX`` or ``--signing-key-file PATH``
signs what we send and accepts only signed frames, as ``amphib-sitl --signing-key`` does.
``fly --lockstep`` needs no SITL: it flies the
plan against the vehicle the plan describes, in its world, in this process on simulated time
(``gcs.lockstep``), as fast as the CPU allows and the same on every run with the same seed.
A user's mistake or a failed operation is one line on stderr and a non-zero exit
(``protocols.console``): 1 when the mission or the operation failed (no vehicle heard, a
transfer that failed, a flight that aborted), 2 for bad usage or input: a plan or file that is
missing or does not validate, and a plan that pre-flight refuses for this vehicle (it is not
where the plan starts, its packs are not the plan's) before anything is sent.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import logging
import sys
import time
from collections.abc import Awaitable, Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from gcs.cli_output import JsonLines, StageBars
from gcs.errors import GcsError
from gcs.sequencer import HOME_TOLERANCE_M
from gcs.station import GroundStation, instance_links
from gcs.transport import ConnectionStringError, parse_connection
from protocols.console import (
    EXIT_FAILED,
    EXIT_OK,
    EXIT_USAGE,
    add_standard_options,
    configure_logging,
)

if TYPE_CHECKING:
    import zenoh

    from gcs.sequencer import FlightSummary, SequencerEvent
    from gcs.vehicle import Vehicle
    from missions.model import Plan

log = logging.getLogger("amphib-gcs")


class UsageError(Exception):
    """A mistake on the command line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message}")


def _verbosity_options(p: argparse.ArgumentParser) -> None:
    """-v/-q after the command too (``amphib-gcs fly -v PLAN``). SUPPRESS: a subcommand that
    is not given them leaves the main parser's count alone."""
    p.add_argument("-v", "--verbose", action="count", default=argparse.SUPPRESS,
                   help="more log output (-v info, -vv debug)")
    p.add_argument("-q", "--quiet", action="count", default=argparse.SUPPRESS,
                   help="errors only (-q), no progress bars")


def _connection_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--instance", type=int, default=None, metavar="I",
                   help="SITL instance whose ground ports to use (default 0)")
    p.add_argument("--links", default="2g4,40m,wired",
                   help="which of instance I's links to open (default 2g4,40m,wired)")
    p.add_argument("--connect", action="append", default=[], metavar="LINK=URL",
                   help="a link by connection string, e.g. 2g4=udpin:127.0.0.1:14550 "
                   "(repeatable; replaces --instance/--links)")
    p.add_argument("--sysid", type=int, default=None, help="vehicle system id (default: the "
                   "first vehicle heard)")
    p.add_argument("--timeout", type=float, default=15.0, metavar="S",
                   help="seconds to wait for the vehicle (default 15)")
    key = p.add_mutually_exclusive_group()
    key.add_argument("--signing-key", default=None, metavar="HEX",
                     help="MAVLink 2 signing key, 64 hex digits (the vehicle's): sign what we "
                     "send, accept only signed frames (and the radios' RADIO_STATUS)")
    key.add_argument("--signing-key-file", default=None, metavar="PATH",
                     help="the same key read from a file (64 hex digits), so that it is not "
                     "on the command line for every user of the machine to see")


def _signing_key(args: argparse.Namespace) -> bytes | None:
    """The key ``--signing-key`` or ``--signing-key-file`` gives (UsageError if bad)."""
    from protocols.signing import SigningKeyError, load_key_file, parse_key
    try:
        if getattr(args, "signing_key", None) is not None:
            return parse_key(args.signing_key, "--signing-key")
        if getattr(args, "signing_key_file", None) is not None:
            return load_key_file(args.signing_key_file, "--signing-key-file")
    except SigningKeyError as exc:
        raise UsageError(f"amphib-gcs: {exc}") from None
    return None


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="amphib-gcs", description="Ground station for the aero-amphibious "
                     "vehicle: fly plans phase by phase over several links.")
    add_standard_options(parser)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    f = sub.add_parser("fly", help="fly a mission plan to the end")
    f.add_argument("plan", help="a plan file, or a ready plan's name (smoke, ...)")
    f.add_argument("--out", type=Path, help="write tlogs, a plot and summary.json here")
    f.add_argument("--resume", action="store_true",
                   help="pick up the mission from the vehicle's current state")
    f.add_argument("--json", action="store_true",
                   help="JSON lines on stdout: each event as it happens, the summary last")
    f.add_argument("--home-tolerance", type=float, default=HOME_TOLERANCE_M, metavar="M",
                   help="how far the vehicle may be from where the plan starts (default "
                   f"{HOME_TOLERANCE_M:g} m); pre-flight refuses to fly farther off")
    f.add_argument("--zenoh-connect", action="append", default=None, metavar="ENDPOINT",
                   help="publish the ground station's state through this zenoh endpoint "
                   "(default: instance I's, tcp/127.0.0.1:7450+I)")
    f.add_argument("--no-zenoh", action="store_true", help="publish nothing on zenoh")
    f.add_argument("--zenoh-user", default=None, metavar="USER",
                   help="log in to the zenoh plane as USER (a SITL started with --zenoh-users), "
                   "with --zenoh-password-file")
    f.add_argument("--zenoh-password-file", default=None, metavar="FILE",
                   help="the password of --zenoh-user: the file's first line")
    f.add_argument("--zenoh-config", default=None, metavar="FILE",
                   help="a zenoh JSON5 configuration to start from (TLS certificates)")
    f.add_argument("--heartbeat-hz", type=float, default=1.0, metavar="HZ",
                   help="our HEARTBEAT rate per second of the vehicle's time (default 1): "
                   "simulated seconds against a sped-up SITL, as its FS_GCS_TIMEOUT")
    lock = f.add_argument_group("lockstep (no SITL needed)")
    lock.add_argument("--lockstep", action="store_true",
                      help="fly against a simulated vehicle in this process, on simulated time, "
                      "flat out: the plan's vehicle and packs, its world and its antennas; "
                      "the same flight (and tlogs) on every run with the same --seed")
    lock.add_argument("--seed", type=int, default=None, metavar="N",
                      help="the simulation's seed: sensor noise, fading, losses (default 0)")
    lock.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                      help="override a vehicle parameter (as amphib-sitl --param); repeatable")
    lock.add_argument("--gps", default=None, metavar="TYPE",
                      help="the vehicle's GPS receiver: m8 (default) or rtk (as amphib-sitl)")
    from missions.vehicles import add_vehicle_options
    add_vehicle_options(f)  # a third-party mission's packs (as the vehicle has them fitted)
    _connection_options(f)
    u = sub.add_parser("upload",
                       help="upload a mission (WPL .waypoints/.txt, .plan, or a .toml phase)")
    u.add_argument("file", help="a WPL (.waypoints, .txt, .mission), .plan or .toml file (read "
                   "by its content), or a ready plan's name")
    u.add_argument("--phase", type=int, default=0, help="the .toml plan's phase (default 0)")
    _connection_options(u)
    d = sub.add_parser("download", help="download the vehicle's mission to a file")
    d.add_argument("file", type=Path)
    _connection_options(d)
    pa = sub.add_parser("params", help="fetch the vehicle's parameters")
    pa.add_argument("names", nargs="*", metavar="NAME", help="only these (default all)")
    pa.add_argument("--json", action="store_true")
    _connection_options(pa)
    s = sub.add_parser("status", help="show the vehicle and its links")
    s.add_argument("--json", action="store_true")
    s.add_argument("--listen", type=float, default=2.0, metavar="S",
                   help="seconds of traffic to gather first (default 2)")
    _connection_options(s)
    c = sub.add_parser("check", help="predict a plan: links per leg, dark periods, energy")
    c.add_argument("plan", help="a plan file, or a ready plan's name")
    c.add_argument("--json", action="store_true")
    add_vehicle_options(c)  # the packs for a third-party mission (it says nothing of them)
    for p in (f, u, d, pa, s, c):
        _verbosity_options(p)
    from gcs.campaign.command import add_campaign_parser
    _verbosity_options(add_campaign_parser(sub))
    pl = sub.add_parser("plot", help="plot tlogs: altitude/depth, links, modes, track",
                        add_help=False)
    pl.add_argument("rest", nargs=argparse.REMAINDER)
    return parser


def _links(args: argparse.Namespace) -> dict[str, str]:
    if args.connect:
        out: dict[str, str] = {}
        for spec in args.connect:
            name, sep, url = spec.partition("=")
            if not sep or not name:
                raise UsageError(f"amphib-gcs: --connect {spec!r}: expected LINK=URL")
            try:
                parse_connection(url)
            except ConnectionStringError as exc:
                raise UsageError(f"amphib-gcs: --connect {name}: {exc}") from None
            out[name] = url
        return out
    names = [n.strip() for n in args.links.split(",") if n.strip()]
    instance = _instance(args)
    if instance < 0:
        raise UsageError(f"amphib-gcs: --instance {instance}: must be 0 or more")
    try:
        return instance_links(instance, names)
    except GcsError as exc:
        raise UsageError(f"amphib-gcs: --links: {exc}") from None


def _instance(args: argparse.Namespace) -> int:
    return 0 if args.instance is None else args.instance


async def _with_vehicle(args: argparse.Namespace,
                        job: Callable[[GroundStation, Vehicle], Awaitable[int]],
                        tlog_dir: Path | None = None) -> int:
    hz = getattr(args, "heartbeat_hz", 1.0)
    async with GroundStation(_links(args), tlog_dir=tlog_dir, signing_key=_signing_key(args),
                             heartbeat_interval_s=1.0 / hz) as gs:
        vehicle = await gs.wait_vehicle(args.sysid, args.timeout)
        return await job(gs, vehicle)


def _plan_path(arg: str | Path) -> Path:
    """The file a PLAN argument names: a path, or a ready plan by name; UsageError if none."""
    from missions.ready import ready_plans, resolve_plan
    path = resolve_plan(arg)
    if not path.exists():
        raise UsageError(f"amphib-gcs: {arg}: no such file, and no ready plan of that name "
                         f"(there are: {', '.join(ready_plans())})")
    return path


def _plan_problems(exc: ValueError) -> UsageError:
    """A PlanError as the command line says it: one line per problem, each naming its file
    and line (``FILE:LINE: WHERE: what``), as ``check`` and ``python -m missions`` print them;
    never a cascade joined into one line."""
    issues = getattr(exc, "issues", None)
    if not issues:
        return UsageError(f"amphib-gcs: {exc}")
    return UsageError("\n".join(str(issue) for issue in issues))


def _load_plan(arg: str | Path, args: argparse.Namespace | None = None) -> Plan:
    """The plan ``arg`` names, loaded and checked: UsageError (exit 2) if it cannot be.
    ``args``: a command line's --aerial-mah, --aquatic-mah, --vehicle, if it has them."""
    import missions
    path = _plan_path(arg)
    try:
        vehicle = missions.vehicle_options(args) if args is not None else None
        return missions.load(path, vehicle=vehicle)
    except missions.PlanError as exc:
        raise _plan_problems(exc) from None
    except (ValueError, OSError) as exc:
        raise UsageError(f"amphib-gcs: {path}: {exc}") from None


def _fly(args: argparse.Namespace) -> int:
    if args.lockstep:
        return _fly_lockstep(args)
    for option, given in (("--seed", args.seed is not None), ("--param", bool(args.param)),
                          ("--gps", args.gps is not None)):
        if given:
            raise UsageError(f"amphib-gcs: {option} applies to --lockstep (a SITL you started "
                             "has its own amphib-sitl options)")
    from gcs.sequencer import Sequencer
    plan = _load_plan(args.plan, args)
    _links(args)  # usage mistakes first, before anything is opened
    _signing_key(args)
    if not args.home_tolerance >= 0:
        raise UsageError(f"amphib-gcs: --home-tolerance {args.home_tolerance:g}: must be 0 m "
                         "or more")
    out: Path | None = args.out
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    publisher = _StatePublisher.maybe(args)
    stream = JsonLines() if args.json else None
    bars = StageBars()

    async def job(gs: GroundStation, vehicle: Vehicle) -> int:
        def on_event(ev: SequencerEvent) -> None:
            if stream is not None:
                stream.event(ev)
            if publisher is not None:
                publisher.publish(vehicle, gs, ev)

        seq = Sequencer(gs, vehicle, plan, log=_progress_lines(args, bars), on_event=on_event,
                        home_tolerance_m=args.home_tolerance, on_progress=bars)
        try:
            summary = await seq.run(resume=args.resume)
        finally:
            bars.close()
        return _report(args, summary, out, stream)

    try:
        code = asyncio.run(_with_vehicle(args, job, tlog_dir=out))
    finally:
        if publisher is not None:
            publisher.close()
    if out is not None:
        _plot_quietly(out, args)
    return code


def _progress_lines(args: argparse.Namespace, bars: StageBars) -> Callable[[str], None] | None:
    """The sequencer's event lines on stdout, unless --json (JSON lines instead) or -q."""
    if args.json or args.quiet:
        return None

    def line(text: str) -> None:
        bars.close()  # a bar on stderr would be torn by the line on a terminal
        print(text, flush=True)

    return line


def _report(args: argparse.Namespace, summary: FlightSummary, out: Path | None,
            stream: JsonLines | None) -> int:
    data = summary.as_dict()
    if out is not None:
        (out / "summary.json").write_text(json.dumps(data, indent=2) + "\n")
    if stream is not None:
        stream.summary(data)
    elif not summary.refused:
        print("\n".join(summary.lines()))
    if summary.refused:  # the plan does not fit this vehicle: the user's input, nothing sent
        print(f"amphib-gcs: {summary.reason}", file=sys.stderr)
        return EXIT_USAGE
    return EXIT_OK if summary.ok else EXIT_FAILED


# Options of ``fly`` that lockstep cannot honour: it has no sockets, no SITL to find and no
# zenoh plane, and its vehicle starts fresh.
_NOT_IN_LOCKSTEP = (("--instance", "instance"), ("--connect", "connect"),
                    ("--zenoh-connect", "zenoh_connect"), ("--zenoh-user", "zenoh_user"),
                    ("--zenoh-password-file", "zenoh_password_file"),
                    ("--zenoh-config", "zenoh_config"), ("--resume", "resume"))


def _fly_lockstep(args: argparse.Namespace) -> int:
    from gcs import lockstep

    for option, dest in _NOT_IN_LOCKSTEP:
        value = getattr(args, dest)
        if value is not None and value is not False and value != []:
            raise UsageError(f"amphib-gcs: --lockstep cannot be combined with {option}: "
                             "lockstep flies its own simulated vehicle in this process, with "
                             "no sockets, no zenoh and a fresh start")
    names = [n.strip() for n in args.links.split(",") if n.strip()]
    unknown = [n for n in names if n not in instance_links(0)]
    if unknown or not names:
        raise UsageError(f"amphib-gcs: --links {args.links!r}: choose from 2g4, 40m, wired")
    params: dict[str, str] = {}
    for item in args.param:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise UsageError(f"amphib-gcs: --param {item!r}: expected NAME=VALUE, for example "
                             "lipo_capacity_mah=3000")
        params[name.strip()] = value.strip()
    try:
        plan = _load_plan(args.plan, args)
        seed = 0 if args.seed is None else args.seed
        config = lockstep.config_for_plan(plan, seed=seed, sysid=args.sysid, params=params,
                                          gps=(args.gps or "m8").strip().lower())
    except GcsError as exc:  # a plan lockstep cannot fly is a usage mistake: nothing started
        raise UsageError(f"amphib-gcs: --lockstep: {exc}") from None
    out: Path | None = args.out
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    stream = JsonLines() if args.json else None
    bars = StageBars()
    key = _signing_key(args)
    if key is not None:  # both ends sign: the vehicle in this process has the key too
        from dataclasses import replace
        config = replace(config, signing_key=key)
    wall0 = time.perf_counter()
    try:
        summary = lockstep.fly_config(plan, config, out=out, links=names,
                                      log=_progress_lines(args, bars),
                                      on_event=None if stream is None else stream.event,
                                      heartbeat_interval_s=1.0 / args.heartbeat_hz,
                                      on_progress=bars)
    finally:
        bars.close()
    wall = time.perf_counter() - wall0
    code = _report(args, summary, out, stream)
    clock = (f"lockstep, seed {seed}: {summary.time_s:.1f} s simulated in {wall:.1f} s of wall "
             f"time ({summary.time_s / max(wall, 1e-9):.0f}x); tlog stamps are simulated time "
             f"from {lockstep.LOCKSTEP_EPOCH}")
    if stream is None and not args.quiet:
        print(clock)
    else:
        log.info("%s", clock)
    if out is not None:
        _plot_quietly(out, args)
    return code


def _plot_quietly(out: Path, args: argparse.Namespace) -> None:
    """The flight's plot beside its tlogs, when the plot extra is installed (its path said
    on stdout, except with --json, whose stdout is JSON lines only)."""
    try:
        from gcs.plot import PlotError, plot_flight
    except ImportError:
        return
    tlogs = sorted(out.glob("*.tlog"))
    if not tlogs:
        return
    try:
        plot_flight(tlogs, out / "flight.png")
    except (PlotError, ImportError) as exc:
        log.warning("no plot: %s", exc)
        return
    if args.json or args.quiet:
        log.info("wrote %s", out / "flight.png")
    else:
        print(f"wrote {out / 'flight.png'}")


class _StatePublisher:
    """Publishes the ground station's view on ``amphib/gcs/<sysid>/state`` (docs/design.md)
    through the SITL's zenoh endpoint; silent if zenoh is not reachable."""

    def __init__(self, session: zenoh.Session) -> None:
        self.session = session

    @classmethod
    def maybe(cls, args: argparse.Namespace) -> _StatePublisher | None:
        if args.no_zenoh:
            return None
        from link_models.zenoh_session import PlaneAuth, PlaneConfigError
        try:
            auth = PlaneAuth.from_options(args.zenoh_user, args.zenoh_password_file,
                                          config_file=args.zenoh_config)
        except PlaneConfigError as exc:  # the user's mistake: say so, before flying
            raise UsageError(f"amphib-gcs: {exc}") from None
        try:
            from link_models.zenoh_session import instance_endpoint, open_session, wait_for_peer
            # A client: everything it publishes goes through the SITL (a router) or the
            # router given, to whoever subscribes there.
            session = open_session(connect=args.zenoh_connect or
                                   [instance_endpoint(_instance(args))], mode="client",
                                   auth=auth)
            wait_for_peer(session, 2.0)  # so the first events are not published to nobody
        except Exception:  # the simulation plane is optional for a ground station
            log.warning("no zenoh router or SITL at %s: the ground station's state is not "
                        "published",
                        ", ".join(args.zenoh_connect or [f"instance {_instance(args)}"]))
            return None
        return cls(session)

    def publish(self, vehicle: Vehicle, gs: GroundStation, event: SequencerEvent) -> None:
        payload = {"event": event.as_dict(), "vehicle": vehicle.state.summary(),
                   "links": {n: s.as_dict() for n, s in gs.link_states(vehicle.sysid).items()}}
        from link_models.zenoh_session import gcs_state_key
        with contextlib.suppress(Exception):  # publishing must never stop a flight
            self.session.put(gcs_state_key(vehicle.sysid), json.dumps(payload))

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.session.close()  # type: ignore[no-untyped-call]  # zenoh's stub leaves it bare


def _upload(args: argparse.Namespace) -> int:
    import missions
    arg = str(args.file)
    try:
        # a file there is read by its content (a TOML plan named .txt is still a plan);
        # otherwise the name decides, and a ready plan's name is a .toml
        fmt = missions.file_format(arg) if Path(arg).is_file() else missions.format_of(
            Path(arg))
    except ValueError as exc:
        if Path(arg).is_file():  # there, but unreadable or no format's
            raise _plan_problems(exc) from None
        if Path(arg).suffix:  # a file of a kind we do not read
            raise UsageError(f"amphib-gcs: {arg}: no such file" if not Path(arg).exists()
                             else f"amphib-gcs: {exc}") from None
        fmt = "toml"  # no extension: a ready plan's name, or a mistake _plan_path says
    try:
        if fmt == "toml":
            path = _plan_path(arg)
            plan = _load_plan(path)
            phases = missions.to_missions(plan)
            if not 0 <= args.phase < len(phases):
                raise UsageError(f"amphib-gcs: {path}: no phase {args.phase} (the plan has "
                                 f"{len(phases)}: 0..{len(phases) - 1})")
            items = phases[args.phase].items
        else:
            path = Path(arg)
            if not path.exists():
                raise UsageError(f"amphib-gcs: {path}: no such file")
            items = missions.mission_items(path)
    except missions.PlanError as exc:
        raise _plan_problems(exc) from None
    except (ValueError, OSError) as exc:
        raise UsageError(f"amphib-gcs: {path}: {exc}") from None

    async def job(gs: GroundStation, vehicle: Vehicle) -> int:
        bars = StageBars()
        try:
            await vehicle.upload_mission(items, progress=bars)
        finally:
            bars.close()
        print(f"uploaded {len(items)} items to vehicle {vehicle.sysid} and verified them")
        return EXIT_OK

    return asyncio.run(_with_vehicle(args, job))


def _download(args: argparse.Namespace) -> int:
    import missions
    path: Path = args.file
    try:
        fmt = missions.format_of(path)
    except ValueError as exc:
        raise UsageError(f"amphib-gcs: {exc}") from None
    if fmt not in ("wpl", "qgc"):
        raise UsageError(f"amphib-gcs: {path}: download writes WPL (.waypoints, .txt, "
                         ".mission) or .plan")
    if not path.parent.is_dir():
        raise UsageError(f"amphib-gcs: {path}: no such directory {path.parent}")

    async def job(gs: GroundStation, vehicle: Vehicle) -> int:
        bars = StageBars()
        try:
            items = await vehicle.download_mission(progress=bars)
        finally:
            bars.close()
        text = missions.dumps_wpl(items) if fmt == "wpl" else missions.dumps_qgc_plan(items)
        try:
            path.write_text(text)
        except OSError as exc:
            raise GcsError(f"cannot write {path}: {exc.strerror or exc}") from None
        print(f"downloaded {len(items)} items from vehicle {vehicle.sysid} to {path}")
        return EXIT_OK

    return asyncio.run(_with_vehicle(args, job))


def _params(args: argparse.Namespace) -> int:
    async def job(gs: GroundStation, vehicle: Vehicle) -> int:
        bars = StageBars(unit="param")
        try:
            values = await vehicle.fetch_params(progress=bars)
        finally:
            bars.close()
        missing = [n for n in args.names if n not in values]
        if missing:  # the vehicle has no such parameter: the name given is wrong
            raise UsageError(f"amphib-gcs: params: vehicle {vehicle.sysid} has no parameter "
                             f"{', '.join(missing)} ({len(values)} parameters)")
        shown = {n: values[n] for n in args.names} if args.names else dict(sorted(values.items()))
        if args.json:
            print(json.dumps(shown, indent=2))
        else:
            for name, value in shown.items():
                print(f"{name:<16} {value:g}")
        return EXIT_OK

    return asyncio.run(_with_vehicle(args, job))


def _status(args: argparse.Namespace) -> int:
    async def job(gs: GroundStation, vehicle: Vehicle) -> int:
        await gs.sleep(max(0.0, args.listen))
        links = gs.link_states(vehicle.sysid)
        if args.json:
            print(json.dumps({"vehicle": vehicle.state.summary(),
                              "links": {n: s.as_dict() for n, s in links.items()}}, indent=2))
            return 0
        s = vehicle.state
        where = "no position" if s.lat_deg is None else \
            f"{s.lat_deg:.6f}, {s.lon_deg:.6f}, {s.relative_alt_m:+.2f} m"
        print(f"vehicle {s.sysid}: {s.mode_name}, {'armed' if s.armed else 'disarmed'}, "
              f"{s.medium_name}, {where}")
        for bid, b in sorted(s.batteries.items()):
            print(f"  battery {bid}: {b.voltage_v} V, {b.remaining_pct} %, "
                  f"{b.consumed_mah} mAh used")
        for st in links.values():
            print(f"  {st.short()}")
        return 0

    return asyncio.run(_with_vehicle(args, job))


def _check(args: argparse.Namespace) -> int:
    from missions import PlanError, vehicle_options
    from missions.predict import check_main
    try:
        vehicle = vehicle_options(args)
    except PlanError as exc:
        raise _plan_problems(exc) from None
    return check_main(str(_plan_path(args.plan)), args.json, vehicle=vehicle)


def _campaign(args: argparse.Namespace) -> int:
    from gcs.campaign.command import campaign_main
    return campaign_main(args)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        if argv[:1] == ["plot"]:
            try:
                from gcs.plot import plot_main
            except ImportError as exc:
                raise GcsError(f"plot needs the plot extra (pip install "
                               f"'amphib-sitl[plot]'): {exc}") from None
            return plot_main(argv[1:])
        args = parser.parse_args(argv)
        configure_logging(args)
        if args.command is None:
            raise UsageError("amphib-gcs: no command given: fly, upload, download, params, "
                             "status, check, campaign or plot (amphib-gcs --help says more)")
        hz = getattr(args, "heartbeat_hz", 1.0)
        if not 0 < hz <= 100:
            raise UsageError(f"amphib-gcs: --heartbeat-hz {hz:g}: must be above 0 and at most "
                             "100")
        run = {"fly": _fly, "upload": _upload, "download": _download, "params": _params,
               "status": _status, "check": _check, "campaign": _campaign}[args.command]
        return run(args)
    except UsageError as exc:
        print(exc, file=sys.stderr)
        return EXIT_USAGE
    except GcsError as exc:
        print(f"amphib-gcs: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("amphib-gcs: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `amphib-gcs params | head`
        return EXIT_OK
