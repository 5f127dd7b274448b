"""``amphib-link``: the link-model tools.

    amphib-link budget --band 2g4|40m [--water fresh|brackish|sea|oil] [--depth M | --height M]
                       [--distance M] [--ground-height M] [--direction down|up|both]
                       [--frame-bytes N] [--temperature C] [--conductivity S/M]
                       [--surface water|ground] [--json]

``budget`` prints the link budget line by line (powers, losses per segment, noise, margin,
PER). ``fault``, ``status`` and ``relay`` are not built yet: they say so and exit 2. A user's
mistake is one line on stderr and exit 2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import replace
from typing import NoReturn

EXIT_USAGE = 2
NOT_BUILT = ("fault", "status")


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
    for name in NOT_BUILT:
        sub.add_parser(name, help="not built yet", add_help=False)
    return parser


def _not_built(command: str) -> int:
    print(f"amphib-link {command}: not built yet (see the open issues); "
          "amphib-link budget works now", file=sys.stderr)
    return EXIT_USAGE


def _budget_inputs(args: argparse.Namespace):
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
    dirs = ("down", "up") if args.direction == "both" else (args.direction,)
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


def _add_relay_parser(sub: argparse._SubParsersAction) -> None:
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
    if not args_list:
        parser.print_usage(sys.stderr)
        return EXIT_USAGE
    if args_list[0] in NOT_BUILT:
        return _not_built(args_list[0])
    try:
        args = parser.parse_args(args_list)
        if getattr(args, "handler", None) is None:
            parser.print_usage(sys.stderr)
            return EXIT_USAGE
        return args.handler(args)
    except UsageError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # `amphib-link budget ... | head`
        return 0
