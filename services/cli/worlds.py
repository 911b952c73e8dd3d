"""``zencomp world``: list the worlds, and generate new ones from a seed."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from shared.config import ConfigError, DefaultsHelpFormatter
from shared.results import write_bytes_atomic
from shared.world_gen import PREFIXES, REGIMES, GenSpec, generate, to_toml
from shared.world_loader import available_worlds
from shared.world_schema import parse_world


def _size(text: str) -> tuple[float, float]:
    width, sep, depth = text.lower().partition("x")
    try:
        return float(width), float(depth)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: write WIDTHxDEPTH in metres, e.g. "
                                         "10x5") from None


def add_parsers(sub: argparse._SubParsersAction) -> None:
    world = sub.add_parser("world", help="list the worlds, or generate one from a seed")
    world.set_defaults(run=run_list)  # each verb sets its own
    verbs = world.add_subparsers(dest="verb", required=True)
    verbs.add_parser("list", help="the worlds found, and how generated ones are named"
                     ).set_defaults(run=run_list)
    gen = verbs.add_parser("generate", help="print a generated world's TOML, or write it with "
                           "--out (same seed, same file)",
                           formatter_class=DefaultsHelpFormatter)
    gen.add_argument("--seed", type=int, required=True)
    gen.add_argument("--size", type=_size, default=None, metavar="WxD",
                     help="interior of the (first) room in metres (default: drawn)")
    gen.add_argument("--boxes", type=int, default=None,
                     help="boxes (default: drawn, 0-3; clutter 5-10, narrow 0-2)")
    gen.add_argument("--rooms", type=int, choices=(1, 2), default=1)
    gen.add_argument("--door", action="store_true",
                     help="with --rooms 2: the door and the patches of the door task (always "
                          "there with two rooms)")
    gen.add_argument("--regime", choices=REGIMES, default=None,
                     help="another kind of world instead of --rooms: clutter (5-10 boxes, "
                          "desks at any angle), narrow (parts joined by gaps near the body's "
                          "width), l or u (open plans), doors3 (three rooms, two doors); "
                          "see shared/world_regimes.py")
    gen.add_argument("--out", default="-", help="file to write (- for standard output)")
    gen.set_defaults(run=run_generate)


def run_list(args: argparse.Namespace) -> int:
    for name in available_worlds():
        print(name)
    names = ", ".join(f"{prefix}:SEED" for prefix in PREFIXES)
    print(f"{names}   generated (see zencomp world generate --help)")
    return 0


def run_generate(args: argparse.Namespace) -> int:
    if args.door and args.rooms != 2:
        raise ConfigError("--door needs --rooms 2 (a door joins two rooms)")
    if args.regime and args.rooms != 1:
        raise ConfigError(f"--regime {args.regime} sets the rooms itself; leave out --rooms")
    spec = GenSpec(seed=args.seed, size_m=args.size, boxes=args.boxes, rooms=args.rooms,
                   regime=args.regime or "")
    doc = generate(spec)
    parse_world(doc, Path(spec.name))  # the same validation as any world file
    text = to_toml(doc)
    if args.out == "-":
        sys.stdout.write(text)
    else:
        write_bytes_atomic(Path(args.out), text.encode())
        print(f"{args.out}: {doc['description']}", file=sys.stderr)
    return 0
