"""``amphib-sitl``: the simulated vehicle's command line.

    amphib-sitl [--instance I] [--fleet N] [--home LAT,LON,ALT,HDG] [--water TYPE|none] ...
    amphib-sitl model-report [--json] [--param NAME=VALUE ...]
    amphib-sitl control-report [--json] [--param NAME=VALUE ...] [--water TYPE]
    amphib-sitl demo [--param NAME=VALUE ...] [--water TYPE]

With no COMMAND it runs the vehicle until SIGINT/SIGTERM (or ``--duration``). The conventions
of ``protocols.console``: exit 0 on success, 1 when the run failed, 2 for a mistake in the
command line or its input (a bad option, a plan that does not load, a port or an instance
already taken), always as one line per mistake on stderr, never a traceback, and nothing
opened; ``--version``; ``-v``/``-q`` (docs/sitl.md, "Log and exit codes").
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, NoReturn

from firmware_sim.vehicle.params import ParameterError, VehicleParams, build_params
from protocols.console import EXIT_FAILED, EXIT_USAGE, add_standard_options, configure_logging
from world.fluids import UnknownFluidError, fluid
from world.world import World, dry_land

if TYPE_CHECKING:
    from firmware_sim.sitl.udp import Address
    from firmware_sim.sitl.vehicle import SitlConfig
    from link_models.budget import GroundAntenna
    from link_models.zenoh_session import PlaneAuth
    from world.geo import Home

    #: What ``--world PLAN`` yields: (world, home, antennas, None), or (None, None, {}, why).
    PlanWorld = tuple[World | None, Home | None, dict[str, tuple[GroundAntenna, ...]],
                      str | None]

#: ``--water none``: no water anywhere (dry land), for the running vehicle only.
NO_WATER = "none"


class UsageError(Exception):
    """A mistake in the command line; its lines go to stderr."""

    def __init__(self, lines: list[str]) -> None:
        self.lines = lines
        super().__init__("; ".join(lines))


def _parse_overrides(items: Sequence[str]) -> dict[str, str]:
    overrides: dict[str, str] = {}
    bad: list[str] = []
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            bad.append(f"--param {item!r}: expected NAME=VALUE, for example mass_kg=0.5")
        else:
            overrides[name.strip()] = value.strip()
    if bad:
        raise UsageError(bad)
    return overrides


def _params(args: argparse.Namespace) -> VehicleParams:
    try:
        return build_params(_parse_overrides(args.param))
    except ParameterError as exc:
        raise UsageError(exc.problems) from None


def _world(args: argparse.Namespace) -> World:
    try:
        return World(fluid=fluid(args.water))
    except UnknownFluidError as exc:
        if str(args.water).strip().lower() == NO_WATER:  # the vehicle's option, not ours
            raise UsageError([f"--water none: {args.command}'s scenarios are in water; "
                              "none (dry land) is for running the vehicle"]) from None
        raise UsageError([str(exc)]) from None


def _cmd_model_report(args: argparse.Namespace) -> int:
    from firmware_sim.reports.model_report import format_model_report, model_report

    report = model_report(_params(args))
    print(json.dumps(report, indent=2) if args.json else format_model_report(report))
    return 0


def _cmd_control_report(args: argparse.Namespace) -> int:
    from firmware_sim.reports.control_report import control_report, format_control_report

    report = control_report(_params(args), _world(args))
    print(json.dumps(report, indent=2) if args.json else format_control_report(report))
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from firmware_sim import scenarios
    from firmware_sim.reports.control_report import control_report, format_control_report
    from firmware_sim.reports.model_report import format_model_report, model_report

    params = _params(args)
    world = _world(args)
    print(format_model_report(model_report(params)))
    print()
    print(format_control_report(control_report(params, world)))
    for run in (scenarios.drop_onto_water, scenarios.dive_and_surface, scenarios.swim,
                scenarios.amphibious_cycle):
        summary = run(params, world)
        print(f"\n== {summary.name} ==")
        for line in summary.lines:
            print(f"  {line}")
    return 0


def _parse_links(items: Sequence[str], option: str) -> dict[str, Address]:
    from firmware_sim.sitl.udp import parse_address
    from protocols.vocabulary import LINKS

    out: dict[str, Address] = {}
    problems = []
    for item in items:
        link, sep, addr = item.partition("=")
        if not sep or link not in LINKS:
            problems.append(f"{option} {item!r}: expected LINK=HOST:PORT with LINK one of "
                            f"{', '.join(LINKS)}")
            continue
        try:
            out[link] = parse_address(addr, f"{option} {link}")
        except ValueError as exc:
            problems.append(str(exc))
    if problems:
        raise UsageError(problems)
    return out


#: Where ``--world PLAN`` comes from: the package that reads plans (``missions``, a layer
#: beside the firmware, not below it) registers ``plan_world(arg, water)`` under this
#: entry-point group with the name ``plan`` (pyproject.toml), so the firmware never imports it.
WORLD_SOURCES = "amphib_sitl.worlds"


def _plan_world(arg: str, water: str | None) -> PlanWorld:
    """(world, home, antennas, None) from a plan's [world], [home] and [[antennas]] (a file,
    or a ready plan by name), or (None, None, {}, why): ``missions.sitl_world.plan_world``,
    found through ``WORLD_SOURCES``."""
    from importlib.metadata import entry_points

    found = entry_points(group=WORLD_SOURCES, name="plan")
    if not found:
        return None, None, {}, "reading a plan needs the missions package, not installed"
    plan_world: Callable[[str, str | None], PlanWorld] = next(iter(found)).load()
    return plan_world(arg, water)


def _run_config(args: argparse.Namespace) -> SitlConfig:
    from pathlib import Path

    from firmware_sim.sitl.vehicle import SitlConfig
    from world.geo import DEFAULT_HOME, HomeError, parse_home

    problems = []
    if not 0 <= args.instance <= 99:
        problems.append(f"--instance {args.instance}: must be 0-99")
    sysid = 1 + args.instance if args.sysid is None else args.sysid
    if not 1 <= sysid <= 254:
        problems.append(f"--sysid {sysid}: must be 1-254")
    speed_text = args.speedup.strip().lower()
    try:
        speedup = math.inf if speed_text in ("max", "inf") else float(speed_text)
        if not (speedup > 0.0):
            raise ValueError
    except ValueError:
        problems.append(f"--speedup {args.speedup!r}: must be a number > 0, or max")
        speedup = 1.0
    try:
        home = DEFAULT_HOME if args.home is None else parse_home(args.home)
    except HomeError as exc:
        problems.append(f"--home: {exc}")
        home = DEFAULT_HOME
    key = None
    from protocols.signing import SigningKeyError, load_key_file, parse_key
    try:
        if args.signing_key is not None:
            key = parse_key(args.signing_key, "--signing-key")
        elif args.signing_key_file is not None:
            key = load_key_file(args.signing_key_file, "--signing-key-file")
    except SigningKeyError as exc:
        problems.append(str(exc))
    world = None
    antennas: dict[str, tuple[GroundAntenna, ...]] = {}
    if args.world is not None:
        world, plan_home, antennas, problem = _plan_world(args.world, args.water)
        if problem:
            problems.append(f"--world {args.world}: {problem}")
        elif args.home is None and plan_home is not None:
            home = plan_home
    water = args.water or (world.fluid.name if world is not None else "fresh")
    if water.strip().lower() == NO_WATER:
        # Dry land, whatever the plan or the default river would have put near home: the
        # vehicle lands on the ground, and refuses the water modes (not floating).
        world, water = dry_land(), "fresh"
    try:
        fluid(water)
    except UnknownFluidError as exc:
        problems.append(f"--water: {exc}, or none for no water")
    for option, endpoints in (("--zenoh-listen", args.zenoh_listen),
                              ("--zenoh-connect", args.zenoh_connect)):
        for endpoint in endpoints:
            proto, sep, where = endpoint.partition("/")
            if not sep or not proto or not where:
                problems.append(f"{option} {endpoint!r}: expected a zenoh endpoint such as "
                                "tcp/127.0.0.1:7450")
    if args.no_zenoh and (args.zenoh_listen or args.zenoh_connect):
        problems.append("--no-zenoh: cannot be combined with --zenoh-listen or --zenoh-connect")
    zenoh_auth = None
    if not problems:
        try:
            zenoh_auth = _zenoh_auth(args)
        except UsageError as exc:
            problems.extend(exc.lines)
    from firmware_sim.sensors.gps import UnknownGpsError, gps_type
    try:
        gps_type(args.gps)
    except UnknownGpsError as exc:
        problems.append(f"--gps: {exc}")
    if args.duration is not None and not args.duration > 0:
        problems.append(f"--duration {args.duration}: must be > 0 s")
    try:
        outs = _parse_links(args.out, "--out")
        binds = _parse_links(args.bind, "--bind")
    except UsageError as exc:
        problems.extend(exc.lines)
        outs, binds = {}, {}
    overrides = {}
    try:
        overrides = _parse_overrides(args.param)
        build_params(overrides)
    except UsageError as exc:
        problems.extend(exc.lines)
    except ParameterError as exc:
        problems.extend(exc.problems)
    fleet = getattr(args, "fleet", None)
    if fleet is not None and fleet < 1:
        problems.append(f"--fleet {fleet}: must be 1 or more")
    if problems:
        raise UsageError(problems)
    config = SitlConfig(sysid=sysid, instance=args.instance, speedup=speedup, home=home,
                      water=water, world=world, antennas=antennas,
                      state_dir=Path(args.state_dir) if args.state_dir else None,
                      wipe=args.wipe, seed=args.seed, signing_key=key, gcs_host=args.gcs_host,
                      outs=outs, binds=binds, vehicle_params=overrides,
                      gps=args.gps.strip().lower(),
                      zenoh=not args.no_zenoh,
                      zenoh_listen=tuple(args.zenoh_listen) if args.zenoh_listen else None,
                      zenoh_connect=tuple(args.zenoh_connect), zenoh_auth=zenoh_auth)
    if fleet is not None:
        from firmware_sim.sitl.fleet import FleetError, fleet_configs
        try:
            fleet_configs(config, fleet)  # every vehicle's instance and sysid, before anything
        except FleetError as exc:
            raise UsageError([str(exc)]) from None
    return config


def _zenoh_auth(args: argparse.Namespace) -> PlaneAuth | None:
    """The simulation plane's credentials from the ``--zenoh-*`` options, checked against
    where it listens and connects: off loopback they are required (``UsageError``, one line,
    before anything is opened)."""
    from link_models.zenoh_session import (
        PlaneAuth,
        PlaneConfigError,
        credential_problems,
        instance_endpoint,
        session_config,
    )

    given = [o for o, v in (("--zenoh-users", args.zenoh_users),
                            ("--zenoh-operator", args.zenoh_operator),
                            ("--zenoh-user", args.zenoh_user),
                            ("--zenoh-password-file", args.zenoh_password_file),
                            ("--zenoh-config", args.zenoh_config)) if v]
    if args.no_zenoh:
        if given:
            raise UsageError([f"--no-zenoh: cannot be combined with {given[0]}"])
        return None
    listen = list(args.zenoh_listen) or [instance_endpoint(args.instance)]
    try:
        auth = PlaneAuth.from_options(args.zenoh_user, args.zenoh_password_file,
                                      args.zenoh_users, args.zenoh_operator, args.zenoh_config)
        config = session_config(listen, args.zenoh_connect, "router", auth)
    except PlaneConfigError as exc:
        raise UsageError([str(exc)]) from None
    problems = credential_problems(listen, args.zenoh_connect, config)
    if problems:
        raise UsageError(problems)
    return auth


def _cmd_run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from firmware_sim.sitl import run
    from firmware_sim.sitl.claims import ClaimTakenError
    from firmware_sim.sitl.persistence import StateDirError
    from firmware_sim.sitl.udp import BindError
    from link_models.zenoh_session import PlaneConfigError

    config = _run_config(args)
    try:
        return run.run(config, duration_s=args.duration,
                       ready=Path(args.ready_file) if args.ready_file else None,
                       fleet=args.fleet)
    except ClaimTakenError as exc:
        instance = config.instance + exc.sysid - config.sysid  # the fleet's vehicle that is
        raise UsageError([f"instance {instance} is busy: another SITL already sends "
                          f"as sysid {exc.sysid} to {exc.ground} ({exc.link}); start this one "
                          "with another --instance (or --sysid)"]) from None
    except BindError as exc:
        raise UsageError([f"{exc.strerror}"]) from None
    except (StateDirError, PlaneConfigError) as exc:
        raise UsageError([str(exc)]) from None
    except OSError as exc:  # the machine refused something mid-run: the run failed
        print(f"amphib-sitl: error: {exc}", file=sys.stderr)
        return EXIT_FAILED


class _RaisingParser(argparse.ArgumentParser):
    """A parser whose mistakes raise ``UsageError`` rather than exit (for a library call)."""

    def error(self, message: str) -> NoReturn:
        command = self.prog.removeprefix("amphib-sitl").strip()  # a subcommand's parser
        raise UsageError([f"{command}: {message}" if command else message])


def build_parser(parser_class: type[argparse.ArgumentParser] = argparse.ArgumentParser
                 ) -> argparse.ArgumentParser:
    parser = parser_class(
        prog="amphib-sitl", description="Simulated aero-amphibious vehicle (SITL).")
    parser.set_defaults(handler=_cmd_run)
    add_standard_options(parser)
    run = parser.add_argument_group("running the vehicle (no COMMAND)")
    run.add_argument("--instance", type=int, default=0, metavar="I",
                     help="instance number: shifts every port (docs/design.md, Ports); default 0")
    run.add_argument("--sysid", type=int, default=None, metavar="N",
                     help="MAVLink system id (default 1 + instance)")
    run.add_argument("--speedup", default="1", metavar="X",
                     help="simulated seconds per wall second, or max (default 1)")
    run.add_argument("--home", default=None, metavar="LAT,LON,ALT,HDG",
                     help="home: degrees, degrees, metres AMSL of the water, heading degrees")
    run.add_argument("--water", default=None, metavar="TYPE",
                     help="fluid preset: fresh, brackish, sea, oil (default fresh, or the "
                     "--world plan's); none: dry land, no water at all")
    run.add_argument("--world", default=None, metavar="PLAN",
                     help="fly in the world a mission plan describes (its water region, "
                     "depth, fluid, bridge) and from its home, unless --home/--water say, "
                     "with its ground antennas ([[antennas]]) on the radio links: a plan "
                     "file or a ready plan's name (smoke, bridge_inspection, ...). Default: "
                     "the river by the default home, where it is on the map (docs/sitl.md)")
    run.add_argument("--gps", default="m8", metavar="TYPE",
                     help="the GPS receiver: m8 (u-blox M8 standalone, 2 m CEP; default) or "
                     "rtk (RTK fixed, 2 cm, fix_type 6): docs/sitl.md")
    run.add_argument("--state-dir", default=None, metavar="DIR",
                     help="keep parameters and the mission here across restarts")
    run.add_argument("--wipe", action="store_true",
                     help="forget the parameters and mission saved in --state-dir")
    run.add_argument("--seed", type=int, default=0, metavar="N",
                     help="seed of every random draw (sensor noise, ...); default 0")
    key = run.add_mutually_exclusive_group()
    key.add_argument("--signing-key", default=None, metavar="HEX",
                     help="MAVLink 2 signing key, 64 hex digits: sign everything, accept only "
                          "signed frames (docs/security.md)")
    key.add_argument("--signing-key-file", default=None, metavar="PATH",
                     help="the same key read from a file, so that it is not on the command "
                          "line")
    run.add_argument("--gcs-host", default="127.0.0.1", metavar="HOST",
                     help="where the ground station listens (default 127.0.0.1)")
    run.add_argument("--out", action="append", default=[], metavar="LINK=HOST:PORT",
                     help="send LINK (2g4, 40m, wired) somewhere else than its default port")
    run.add_argument("--bind", action="append", default=[], metavar="LINK=HOST:PORT",
                     help="bind LINK's local socket to this address (default any free port)")
    run.add_argument("--zenoh-listen", action="append", default=[], metavar="ENDPOINT",
                     help="simulation plane: listen here instead of tcp/127.0.0.1:(7450 + I); "
                          "repeatable")
    run.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT",
                     help="simulation plane: also join this zenoh router (or peer); repeatable")
    run.add_argument("--ready-file", default=None, metavar="FILE",
                     help="write FILE (JSON: the vehicle's sockets per link, the simulation "
                     "plane's endpoints, the pid) once up, and remove it at the end: for "
                     "programs that start the SITL (docs/sitl.md)")
    run.add_argument("--no-zenoh", action="store_true",
                     help="no simulation plane (no truth, link state or fault injection)")
    run.add_argument("--zenoh-users", default=None, metavar="FILE",
                     help="simulation plane: accept only these users (zenoh's user/password "
                          "dictionary, user:password a line); required to listen off loopback")
    run.add_argument("--zenoh-operator", action="append", default=[], metavar="USER",
                     help="simulation plane: only these users may inject, list or clear faults "
                          "(default every user); repeatable")
    run.add_argument("--zenoh-user", default=None, metavar="USER",
                     help="simulation plane: log in as USER where --zenoh-connect goes "
                          "(required off loopback), with --zenoh-password-file")
    run.add_argument("--zenoh-password-file", default=None, metavar="FILE",
                     help="the password of --zenoh-user: the file's first line")
    run.add_argument("--zenoh-config", default=None, metavar="FILE",
                     help="simulation plane: a zenoh JSON5 configuration to start from (TLS, "
                          "access control); where to listen and connect still come from the "
                          "options above")
    run.add_argument("--fleet", type=int, default=None, metavar="N",
                     help="run N vehicles in this process: vehicle k is instance I + k with "
                          "sysid S + k, its own ports, plane endpoint and --state-dir "
                          "subdirectory instance-<I+k> (docs/sitl.md, Fleets)")
    run.add_argument("--duration", type=float, default=None, metavar="S",
                     help="stop after S simulated seconds")
    run.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                     help="override a vehicle parameter; repeatable")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    def add(name: str, handler: Callable[[argparse.Namespace], int], help_: str,
            water: bool = False) -> argparse.ArgumentParser:
        cmd = sub.add_parser(name, help=help_, description=help_)
        # -v/-q after the command too; SUPPRESS so that a subcommand's default does not
        # overwrite what was given before it.
        cmd.add_argument("-v", "--verbose", action="count", default=argparse.SUPPRESS,
                         help="more log output")
        cmd.add_argument("-q", "--quiet", action="count", default=argparse.SUPPRESS,
                         help="less log output")
        cmd.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                         help="override a vehicle parameter, with a unit if you like "
                              "(mass_kg=500g); repeatable")
        if water:
            cmd.add_argument("--water", default="fresh", metavar="TYPE",
                             help="fluid preset: fresh, brackish, sea, oil (default fresh)")
        cmd.set_defaults(handler=handler)
        return cmd

    report = add("model-report", _cmd_model_report,
                 "the paper's worked example recomputed, beside its printed values")
    report.add_argument("--json", action="store_true", help="print JSON")
    control = add("control-report", _cmd_control_report,
                  "linearised models, transfer functions, gains, poles and margins", water=True)
    control.add_argument("--json", action="store_true", help="print JSON")
    add("demo", _cmd_demo, "the model and control reports and short physics scenarios",
        water=True)
    return parser


def config_from_argv(argv: Sequence[str]) -> SitlConfig:
    """The ``SitlConfig`` that ``amphib-sitl ARGV`` would run (the options as a user types
    them: ``["--world", "plan.toml", "--param", "lipo_capacity_mah=2000"]``); ``UsageError``
    with every problem otherwise. Nothing is opened."""
    args = build_parser(_RaisingParser).parse_args(_join_negative_home(list(argv)))
    if args.command is not None:
        raise UsageError([f"{args.command!r} is a command, not a SITL option"])
    return _run_config(args)


def _join_negative_home(argv: Sequence[str]) -> list[str]:
    """``--home -33.86,151.2,0,0`` (southern or western) would read as an option to argparse:
    join it into ``--home=-33.86,...``."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        if argv[i] == "--home" and i + 1 < len(argv) and argv[i + 1][:2].replace(".", "0") in {
                f"-{d}" for d in "0123456789"}:
            out.append(f"--home={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def main(argv: Sequence[str] | None = None) -> int:
    from firmware_sim.sitl.console import configure_sitl_log

    try:
        args = build_parser(_RaisingParser).parse_args(
            _join_negative_home(sys.argv[1:] if argv is None else argv))
        configure_logging(args)
        configure_sitl_log(args)
        return int(args.handler(args))
    except UsageError as exc:
        for line in exc.lines:
            print(f"amphib-sitl: error: {line}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
