"""``zencomp record``, ``zencomp replay`` and ``zencomp info``: keep runs, play them back."""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from pathlib import Path
from typing import TextIO

from shared.bus import SessionAbortedError, StopFlag, add_zenoh_args, options_from_args
from shared.config import ConfigError
from shared.keys import ALL_ROBOT_KEYS, DEFAULT_ROBOT_ID


def add_record_args(parser: argparse.ArgumentParser) -> None:
    env = os.environ
    parser.add_argument("-k", "--key", action="append", default=None, metavar="KEYEXPR",
                        help=f"key expression to record, repeatable (default {ALL_ROBOT_KEYS})")
    parser.add_argument("-o", "--out", type=Path, default=Path("zencomp.mcap"),
                        help="MCAP file to write")
    parser.add_argument("--duration", type=float, default=0.0,
                        help="stop after this many seconds (0: until Ctrl-C)")
    parser.add_argument("--robot", default=env.get("ZENCOMP_ROBOT", DEFAULT_ROBOT_ID),
                        help="kept in the file's metadata")
    parser.add_argument("--world", default=env.get("ZENCOMP_WORLD", ""),
                        help="kept in the file's metadata")
    parser.add_argument("--seed", default=env.get("ZENCOMP_SEED", ""),
                        help="kept in the file's metadata")
    parser.add_argument("--foxglove", action="store_true",
                        help="also write Foxglove's schemas beside the raw channels (the "
                             "world's walls and boxes need --world)")
    parser.add_argument("--ros2", action="store_true",
                        help="write the file in ROS 2's own profile instead: the ROS 2 "
                             "bridge's topics as CDR, for ros2 bag play and Foxglove (needs "
                             "the ros2 extra; /map needs --world)")
    parser.add_argument("--ros-namespace", default="/",
                        help="with --ros2: the topics' namespace, e.g. /robot1")
    parser.add_argument("--log-level", default="INFO")
    add_zenoh_args(parser)


def add_parsers(sub: argparse._SubParsersAction) -> None:
    record = sub.add_parser("record", help="record key expressions to an MCAP file, like "
                            "ros2 bag record")
    add_record_args(record)
    replay = sub.add_parser("replay", help="publish a recording back onto the bus, paced")
    replay.add_argument("file", type=Path)
    replay.add_argument("--speed", type=float, default=1.0,
                        help="playback speed (0: as fast as possible)")
    replay.add_argument("--loop", action="store_true", help="start again at the end")
    replay.add_argument("-k", "--key", action="append", default=None, metavar="KEYEXPR",
                        help="replay only keys matching this expression, repeatable")
    replay.add_argument("--remap", action="append", default=[], metavar="FROM=TO",
                        help="publish keys under FROM under TO instead (e.g. r0=r1 under robot/)")
    add_zenoh_args(replay)
    info = sub.add_parser("info", help="what a recording holds: keys, counts, rates, span")
    info.add_argument("file", type=Path)
    info.add_argument("--json", action="store_true", help="print the summary as JSON")
    record.set_defaults(run=lambda args: run_record(args, args.argv))
    replay.set_defaults(run=run_replay)
    info.set_defaults(run=run_info)


def foxglove_view(world: str):
    """A Foxglove converter, with the world's scene when a world is named."""
    from shared.foxglove_view import FoxgloveView
    from shared.world_loader import load_world
    return FoxgloveView(load_world(world) if world else None)


def ros2_target(args: argparse.Namespace):
    """``(world or None, namespace)`` for ``--ros2``, or None."""
    if not getattr(args, "ros2", False):
        return None
    from shared.world_loader import load_world
    try:
        import rosbags  # noqa: F401 - only to say what is missing, before anything starts
    except ModuleNotFoundError as exc:
        raise ConfigError("--ros2 needs the ros2 extra: pip install -e '.[ros2]'") from exc
    from shared.ros2.names import check_namespace
    return (load_world(args.world) if args.world else None, check_namespace(args.ros_namespace))


def run_record(args: argparse.Namespace, argv: list[str] | None = None) -> int:
    """Record until Ctrl-C or ``--duration``; ``argv`` (from ``record`` on) goes in the file."""
    import logging

    from services.record.bus import record_bus
    from services.record.mcapfile import Recorder
    logging.basicConfig(level=args.log_level.upper(), stream=sys.stderr,
                        format="%(asctime)s %(levelname)s record: %(message)s")
    stop = StopFlag().install()
    key_exprs = args.key or [ALL_ROBOT_KEYS]
    metadata = {"robot": args.robot, "world": args.world, "seed": str(args.seed),
                "keys": " ".join(key_exprs),
                "command": shlex.join(["zencomp", *(argv or sys.argv[1:])])}
    recorder = Recorder(args.out, metadata, foxglove=foxglove_view(args.world)
                        if args.foxglove else None, ros2=ros2_target(args))
    try:
        samples = record_bus(options_from_args(args), key_exprs, recorder, stop,
                             args.duration, robot=args.robot)
    except SessionAbortedError:
        samples = None
    finally:
        recorder.close()
    written = sum(recorder.written.values())
    logging.getLogger("zencomp.record").info(
        "wrote %d messages on %d keys to %s; skipped %d malformed, %d on unknown keys, "
        "%d oversized, %d behind", written, len(recorder.written), args.out,
        sum(recorder.malformed.values()), sum(recorder.unknown.values()),
        samples.oversized if samples else 0, samples.overflowed if samples else 0)
    return 0


def run_replay(args: argparse.Namespace) -> int:
    from services.record.bus import Remap, ReplayConfig, replay_bus
    if not args.file.is_file():
        raise ConfigError(f"{args.file}: no such recording")
    config = ReplayConfig(speed=args.speed, loop=args.loop, key_exprs=tuple(args.key or ()),
                          remaps=tuple(Remap.parse(r) for r in args.remap))
    stop = StopFlag().install()
    try:
        sent = replay_bus(options_from_args(args), args.file, config, stop)
    except SessionAbortedError:
        return 0
    sys.stderr.write(f"replayed {sent} messages from {args.file}\n")
    return 0


def run_info(args: argparse.Namespace, out: TextIO = sys.stdout) -> int:
    from services.record.mcapfile import summarise
    if not args.file.is_file():
        raise ConfigError(f"{args.file}: no such recording")
    summary = summarise(args.file)
    if args.json:
        out.write(json.dumps(summary, indent=2) + "\n")
        return 0
    meta = dict(summary["metadata"].get("zencomp", {}))
    heard = summary["metadata"].get("zencomp.heard", {}).get("world")
    if not meta.get("world") and heard:
        meta["world"] = f"{heard} (named on sim/clock)"
    out.write(f"file:      {summary['path']}{'' if summary['complete'] else ' (cut off)'}\n"
              f"duration:  {summary['duration_s']:.3f} s\n"
              f"messages:  {summary['messages']} ({summary['payload_bytes']} payload bytes)\n")
    for name in ("world", "seed", "robot", "command"):
        if meta.get(name):
            out.write(f"{name + ':':<10} {meta[name]}\n")
    width = max((len(k) for k in summary["keys"]), default=3)
    out.write(f"{'key':<{width}}  {'count':>8}  {'rate':>9}\n")
    for key, row in summary["keys"].items():
        out.write(f"{key:<{width}}  {row['count']:>8}  {row['rate_hz']:>6.1f} Hz\n")
    return 0
